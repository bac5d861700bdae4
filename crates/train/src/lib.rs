//! Training and evaluation of panorama depth networks: the BerHu loss, the reference's nine depth
//! metrics, and (as they land) the optimiser, the loops and resumable run directories.

pub mod loss;
pub mod metrics;
pub mod plot;
