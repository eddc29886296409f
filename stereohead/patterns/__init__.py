"""Gray+depth network input patterns and labelled pattern datasets.

``extract`` turns a head crop into a pattern; ``dataset`` turns rendered datasets
into sharded, resumable pattern datasets (:func:`build_patterns`) and reads them
(:func:`open_patterns`); ``preview`` draws contact sheets of them.
"""

from .dataset import PatternDataset, PatternSample, PatternWriter, build_patterns, open_patterns
from .extract import (ANCHORS, CHANNELS, DEFAULT_ANCHOR, HEAD_DEPTH_RANGE_M, KINDS, PATTERN_ASPECT, PATTERN_HEIGHT,
                      PATTERN_WIDTH, check_kind, equalize_histogram, extract_pattern, pattern_box, select_channels)
from .preview import pattern_sheet

__all__ = [
    "ANCHORS", "CHANNELS", "DEFAULT_ANCHOR", "HEAD_DEPTH_RANGE_M", "KINDS",
    "PATTERN_ASPECT", "PATTERN_HEIGHT", "PATTERN_WIDTH",
    "check_kind", "equalize_histogram", "extract_pattern", "pattern_box", "select_channels",
    "PatternDataset", "PatternSample", "PatternWriter", "build_patterns", "open_patterns", "pattern_sheet",
]
