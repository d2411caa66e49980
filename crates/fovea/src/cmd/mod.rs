//! One module per subcommand.

pub mod collect;
pub mod common;
pub mod dataset;
pub mod demo;
pub mod sim;
