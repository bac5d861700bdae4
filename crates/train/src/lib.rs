//! pano-train
