//! pano-data
