//! pano-model
