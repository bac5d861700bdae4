//! Training and evaluation of panorama depth networks: the BerHu loss, the reference's nine depth
//! metrics, Adam, the training and evaluation loops, and resumable run directories.

mod backward;
pub mod checkpoint;
pub mod config;
pub mod distill;
mod epoch;
mod error;
pub mod evaluate;
pub mod loaders;
pub mod loss;
pub mod metrics;
pub mod optim;
pub mod plot;
pub mod protocol;
pub mod report;
pub mod reporter;
pub mod run;
pub mod runlog;
pub mod samples;
pub mod shard;
pub mod ssi;
pub mod start;

pub use backward::backward;
pub use error::{Result, TrainError};
