"""Swarm methods: the protocol and registry, ADOC and the baselines PDF-APF, SAPF and SPP."""

from .adoc import ADOCMethod
from .baselines import PDFAPFMethod, SAPFMethod, SPPMethod, SPPReplanRecord, assign_goals
from .registry import method_factory, method_names, register_method

__all__ = [
    "ADOCMethod",
    "register_method",
    "method_names",
    "method_factory",
    "PDFAPFMethod",
    "SAPFMethod",
    "SPPMethod",
    "assign_goals",
    "SPPReplanRecord",
]
