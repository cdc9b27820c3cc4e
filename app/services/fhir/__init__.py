"""HL7 FHIR R4B: export of a stored analysis as a Bundle, import of a Patient and an
Observation of radiograph measurements, and the HIPSTRESS CodeSystem.

Every resource is built as JSON and validated by the ``fhir.resources.R4B`` models before
it leaves (they check structure, not terminology: the codes are checked here). The
profile — codes, units, how corrections and necroses are expressed — is described in
``docs/integration.md``.

Corrections: analyses are immutable, so a superseded analysis is still a ``final``
Observation (its numbers are what was measured then). The bundle of a superseded analysis
carries the extension :data:`EXT_SUPERSEDED_BY` (a reference to the correcting analysis)
and a note; the correction's Observation has ``derivedFrom`` the previous one. The
statuses ``amended`` / ``entered-in-error`` would claim that the old record itself was
changed or wrong, which it is not.

The subjects: :mod:`~app.services.fhir.codes` (code systems, units, extensions and the
HIPSTRESS CodeSystem), :mod:`~app.services.fhir.export` (the Patient, Observation and
DiagnosticReport of an analysis in a Bundle), :mod:`~app.services.fhir.parsing`
(:class:`FhirInvalid`, OperationOutcome, reading an incoming Patient or Observation)
and :mod:`~app.services.fhir.importing` (storing what was read).
"""

from __future__ import annotations

# "X as X": names not in __all__ (as before the split), still importable from here.
from app.services.fhir.codes import (
    CODESYSTEM_URL,
    DEFAULT_IDENTIFIER_SYSTEM,
    FHIR_JSON,
    codesystem,
)
from app.services.fhir.codes import CONCEPTS_OTHER as CONCEPTS_OTHER
from app.services.fhir.codes import CRITERIA_CODES as CRITERIA_CODES
from app.services.fhir.codes import EXT_LATERALITY as EXT_LATERALITY
from app.services.fhir.codes import EXT_SUPERSEDED_BY as EXT_SUPERSEDED_BY
from app.services.fhir.codes import INPUT_CODES as INPUT_CODES
from app.services.fhir.codes import INTACT_SUFFIX as INTACT_SUFFIX
from app.services.fhir.codes import LOINC as LOINC
from app.services.fhir.codes import LOINC_BODY_WEIGHT as LOINC_BODY_WEIGHT
from app.services.fhir.codes import NECROSIS_CODES as NECROSIS_CODES
from app.services.fhir.codes import OBS_CATEGORY as OBS_CATEGORY
from app.services.fhir.codes import READINGS as READINGS
from app.services.fhir.codes import RESULT_CODES as RESULT_CODES
from app.services.fhir.codes import SCT_HIP_JOINT as SCT_HIP_JOINT
from app.services.fhir.codes import SCT_LATERALITY as SCT_LATERALITY
from app.services.fhir.codes import SCT_SIDE as SCT_SIDE
from app.services.fhir.codes import SNOMED as SNOMED
from app.services.fhir.codes import UCUM as UCUM
from app.services.fhir.codes import V2_0074 as V2_0074
from app.services.fhir.export import analysis_bundle
from app.services.fhir.importing import import_resource
from app.services.fhir.parsing import FhirInvalid, operation_outcome

__all__ = [
    "CODESYSTEM_URL",
    "DEFAULT_IDENTIFIER_SYSTEM",
    "FHIR_JSON",
    "FhirInvalid",
    "codesystem",
    "analysis_bundle",
    "import_resource",
    "operation_outcome",
]
