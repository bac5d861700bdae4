//! Command-line parsers for the library's named choices: the library crates own the names
//! (`DatasetKind::name`, `Split::name`) and stay free of clap; here clap lists them in `--help`
//! and in its error for a wrong value.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use pano_data::prediction::PredKind;
use pano_data::{DatasetKind, Split};
use pano_model::NetKind;
use pano_train::protocol::{Protocol, Weight};

/// `--dataset`: one of [`DatasetKind::ALL`] by name.
pub fn dataset() -> impl TypedValueParser<Value = DatasetKind> {
    PossibleValuesParser::new(DatasetKind::ALL.map(DatasetKind::name)).map(|name| {
        DatasetKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .expect("clap checked the name")
    })
}

/// `--split`: one of [`Split::ALL`] by name.
pub fn split() -> impl TypedValueParser<Value = Split> {
    PossibleValuesParser::new(Split::ALL.map(Split::name)).map(|name| {
        Split::ALL
            .into_iter()
            .find(|s| s.name() == name)
            .expect("clap checked the name")
    })
}

/// `--net`: `unifuse` or `equi` (the network names, matched ignoring case).
pub fn net() -> impl TypedValueParser<Value = NetKind> {
    PossibleValuesParser::new(["unifuse", "equi"])
        .map(|name| name.parse().expect("clap checked the name"))
}

/// `--protocol`: one of [`Protocol::ALL`] by name.
pub fn protocol() -> impl TypedValueParser<Value = Protocol> {
    PossibleValuesParser::new(Protocol::ALL.map(|p| p.name))
        .map(|name| Protocol::by_name(&name).expect("clap checked the name"))
}

/// `--weight`: one of [`Weight::ALL`] by name.
pub fn weight() -> impl TypedValueParser<Value = Weight> {
    PossibleValuesParser::new(Weight::ALL.map(Weight::name)).map(|name| {
        Weight::ALL
            .into_iter()
            .find(|w| w.name() == name)
            .expect("clap checked the name")
    })
}

/// `--pred-kind`: one of [`PredKind::ALL`] by name.
pub fn pred_kind() -> impl TypedValueParser<Value = PredKind> {
    PossibleValuesParser::new(PredKind::ALL.map(PredKind::name)).map(|name| {
        PredKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .expect("clap checked the name")
    })
}
