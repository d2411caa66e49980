//! One module per subcommand.

pub mod collect;
pub mod dataset;
pub mod demo;
pub mod sim;
