"""HIPSTRESS scientific core: hip joint force, contact stress, necrosis and clinical
indices from an antero-posterior radiograph (pure numpy/scipy; SI units inside).

See ``docs/models.md`` for the equations and their validity, and
``docs/models.md`` §9 for the published reference values the tests reproduce.
"""

from hipmodel.analysis import (
    BATCH_REASONS,
    BatchResult,
    BatchStress,
    HipAnalysis,
    NecroticCap,
    analyse_batch,
    analyse_force,
    analyse_hip,
)
from hipmodel.cup import CupHole, CupResult, cup_stress, cup_stress_single
from hipmodel.force import ForceResult, resultant_force
from hipmodel.indices import Classification, Criterion, classify
from hipmodel.necrosis import NecrosisResult, necrosis_stress, necrosis_stress_numerical
from hipmodel.stress import (
    StressResult,
    contact_stress,
    contact_stress_frontal,
    pelvic_to_acetabular,
    stress_field,
)
from hipmodel.validation import PARAMETERS, InputRangeError, ModelDomainError, Parameter

#: Version of the models; stored with every analysis so results stay traceable.
MODEL_VERSION = "hipstress-models 1.1.0"

__all__ = [
    "MODEL_VERSION",
    "BATCH_REASONS",
    "BatchResult",
    "BatchStress",
    "Classification",
    "Criterion",
    "CupHole",
    "CupResult",
    "ForceResult",
    "HipAnalysis",
    "InputRangeError",
    "ModelDomainError",
    "NecrosisResult",
    "NecroticCap",
    "PARAMETERS",
    "Parameter",
    "StressResult",
    "analyse_batch",
    "analyse_force",
    "analyse_hip",
    "classify",
    "contact_stress",
    "contact_stress_frontal",
    "cup_stress",
    "cup_stress_single",
    "necrosis_stress",
    "necrosis_stress_numerical",
    "pelvic_to_acetabular",
    "resultant_force",
    "stress_field",
]
