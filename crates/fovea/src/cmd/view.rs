//! `fovea view PATH`: a dataset or an evaluation folder in the browser (crate `fovea-view`).

use anyhow::Result;
use clap::Args;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;

/// Arguments of `fovea view`.
#[derive(Args)]
pub struct ViewArgs {
    /// A dataset (meta/info.json) or an evaluation folder (summary.json, episodes.jsonl).
    path: PathBuf,
    /// Address to listen on: loopback by default; another one shows the data to the network.
    #[arg(long, default_value = "127.0.0.1")]
    host: IpAddr,
    /// Port (0: any free one; the address is printed).
    #[arg(long, default_value_t = 8010)]
    port: u16,
}

/// Serves until interrupted.
pub fn run(a: &ViewArgs) -> Result<()> {
    if !a.host.is_loopback() {
        eprintln!(
            "warning: --host {} serves {} to everyone who can reach this machine",
            a.host,
            a.path.display()
        );
    }
    let viewer = fovea_view::Viewer::start(&a.path, SocketAddr::new(a.host, a.port))?;
    println!("open http://{}/ in a browser (Ctrl-C stops)", viewer.addr());
    println!("listening on {}", viewer.addr());
    viewer.wait();
    Ok(())
}
