//! One module per subcommand.

pub mod ablate;
pub mod collect;
pub mod common;
pub mod compare;
pub mod dataset;
pub mod demo;
pub mod endpoints;
pub mod eval;
pub mod policy;
pub mod report;
pub mod sim;
pub mod teleop;
pub mod train;
pub mod view;
