//! Command-line parsers for the library's named choices: the library crates own the names
//! (`DatasetKind::name`, `Split::name`) and stay free of clap; here clap lists them in `--help`
//! and in its error for a wrong value.

use clap::builder::{PossibleValuesParser, TypedValueParser};
use pano_data::{DatasetKind, Split};
use pano_model::NetKind;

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
