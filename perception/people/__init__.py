"""People seen by the stereo pair, from geometry alone: detection (:mod:`.detect`) and the
pipeline that ranges every person (:mod:`.pipeline`)."""

from stereotrack.perception.people.detect import (
    FloorParams,
    FloorPlane,
    GateParams,
    PeopleDetector,
    PeopleDetectorParams,
    PersonDetection,
    StereoGeometry,
)
from stereotrack.perception.people.pipeline import (
    CoarseParams,
    PeoplePipeline,
    PeoplePipelineParams,
    PersonEstimate,
)

__all__ = [
    "CoarseParams",
    "FloorParams",
    "FloorPlane",
    "GateParams",
    "PeopleDetector",
    "PeopleDetectorParams",
    "PeoplePipeline",
    "PeoplePipelineParams",
    "PersonDetection",
    "PersonEstimate",
    "StereoGeometry",
]
