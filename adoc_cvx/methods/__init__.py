"""Swarm methods: the protocol and registry, ADOC and the baselines PDF-APF, SAPF and SPP."""

from .adoc import ADOCMethod
from .base import MethodFactory, MethodTarget, SwarmMethod
from .baselines import PDFAPFMethod, SAPFMethod, SPPMethod, SPPReplanRecord, assign_goals
from .registry import method_factory, method_names, register_method

__all__ = [
    "ADOCMethod",
    "MethodTarget",
    "SwarmMethod",
    "register_method",
    "method_names",
    "method_factory",
    "MethodFactory",
    "PDFAPFMethod",
    "SAPFMethod",
    "SPPMethod",
    "assign_goals",
    "SPPReplanRecord",
]
