//! Training and evaluation of panorama depth networks: the BerHu loss, the reference's nine depth
//! metrics, Adam, the training and evaluation loops, and resumable run directories.

pub mod checkpoint;
mod error;
pub mod loss;
pub mod metrics;
pub mod optim;
pub mod plot;
pub mod progress;

pub use error::{Result, TrainError};
