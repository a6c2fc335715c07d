"""The paper's decision block (Fig. 2-5): active perception, volume check, threat levels."""

from shields.decision.active_perception import Perception, SonarRing, active_perception
from shields.decision.block import DecisionBlock, arbitrate
from shields.decision.config import DecisionConfig
from shields.decision.threat_levels import StoppingModel, ThreatClassifier, ThreatLevel
from shields.decision.volume_check import VolumeHit, check_volume

__all__ = [
    "DecisionBlock",
    "DecisionConfig",
    "Perception",
    "SonarRing",
    "StoppingModel",
    "ThreatClassifier",
    "ThreatLevel",
    "VolumeHit",
    "active_perception",
    "arbitrate",
    "check_volume",
]
