//! `fovea endpoints`: a family of pre-registered primary endpoints (a TOML file), each an exact
//! McNemar test on paired seeds, with Holm's correction over the family.

use anyhow::{Context, Result};
use clap::Args;
use fovea_eval::endpoints::{EndpointFamily, FamilyOutcome};
use std::path::PathBuf;

/// Arguments of `fovea endpoints`.
#[derive(Args, Clone, Debug)]
pub struct EndpointsArgs {
    /// The endpoints file (`[[endpoint]]` tables: name, claim, a, b, task_variants, pairs;
    /// `alpha`), its folders relative to it: docs/results/cpu-protocol/endpoints.toml.
    pub file: PathBuf,
    /// Write the outcomes as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Runs `fovea endpoints`; returns the family's outcomes.
pub fn run(a: &EndpointsArgs) -> Result<FamilyOutcome> {
    let family = EndpointFamily::read(&a.file)?;
    let base = a.file.parent().unwrap_or(std::path::Path::new("."));
    let outcome = family.test(base)?;
    println!("{outcome}");
    if let Some(path) = &a.json {
        fovea_sim::image::write_atomic(path, serde_json::to_string_pretty(&outcome)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(outcome)
}
