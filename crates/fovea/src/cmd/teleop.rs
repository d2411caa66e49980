//! `fovea teleop serve | bot | fuzz`: human teleoperation with gaze, its scripted client, and
//! a hostile client for robustness checks.

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use fovea_data::format::DatasetFormat;
use fovea_teleop::bot::{run_bot, BotConfig};
use fovea_teleop::protocol::{token_query, ws_url, Transport};
use fovea_teleop::server::{ServeConfig, Server};
use fovea_teleop::session::SessionConfig;
use fovea_teleop::webrtc::firestore::FirestoreConfig;
use fovea_teleop::webrtc::link::LinkConfig;
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;

/// Subcommands of `fovea teleop`.
#[derive(Subcommand)]
pub enum TeleopCommand {
    /// Serves the simulation to one operator (browser page at http://HOST:PORT/) and records
    /// the episodes they save, with their gaze, into a LeRobot dataset.
    Serve(Box<ServeArgs>),
    /// A scripted client: replays the scripted expert's poses and gaze through the protocol.
    Bot(BotArgs),
    /// A hostile client: floods a server with mutated, malformed, oversize and binary
    /// messages (and some valid controls) from one connection; prints what it sent and the
    /// error replies it got.
    Fuzz(FuzzArgs),
}

/// Where a client finds the server (`fovea teleop bot`, `fovea teleop fuzz`).
#[derive(Args)]
pub struct ServerAddressArgs {
    /// Server host.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Server port.
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// The server's token, if it has one.
    #[arg(long)]
    token: Option<String>,
}

/// Arguments of `fovea teleop fuzz`.
#[derive(Args)]
pub struct FuzzArgs {
    #[command(flatten)]
    server: ServerAddressArgs,
    /// Messages to send at most.
    #[arg(long, default_value_t = 100_000)]
    messages: u64,
    /// Stop sending after this many seconds.
    #[arg(long, default_value_t = 15.0)]
    seconds: f64,
    /// Seed of the mutations.
    #[arg(long, default_value_t = 7)]
    seed: u64,
}

/// Arguments of `fovea teleop serve`.
#[derive(Args)]
pub struct ServeArgs {
    /// Task.
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>(), default_value = "thread-needle")]
    task: fovea_sim::Task,
    /// Task variant of every episode.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::named::<fovea_sim::TaskVariant>(), default_value = "in-distribution")]
    task_variant: fovea_sim::TaskVariant,
    /// Dataset folder (created, or appended to).
    #[arg(long)]
    out: PathBuf,
    /// Address to bind; anything but a loopback address needs --token.
    #[arg(long, default_value = "127.0.0.1")]
    host: IpAddr,
    /// Port (0: any free port; the one chosen is printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Secret that clients must present (`/?token=…`).
    #[arg(long)]
    token: Option<String>,
    /// Stereo image width, pixels.
    #[arg(long, default_value_t = 320)]
    width: u32,
    /// Stereo image height, pixels.
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Frame rate, Hz.
    #[arg(long, default_value_t = 25.0)]
    fps: f64,
    /// Step once per acknowledged frame instead of at --fps (deterministic; tests, benchmarks).
    #[arg(long)]
    lockstep: bool,
    /// JPEG quality 1..=100.
    #[arg(long, default_value_t = 85)]
    jpeg_quality: u8,
    /// Also save episodes that did not reach the task's highest reward.
    #[arg(long)]
    keep_failed: bool,
    /// Stop after this many saved episodes (default: run until interrupted).
    #[arg(long)]
    episodes: Option<u64>,
    /// Seed of the first episode (default: after the dataset's highest seed).
    #[arg(long)]
    seed_start: Option<u64>,
    /// Step budget per episode at 25 Hz (1500 = 60 s: people are slower than the expert).
    #[arg(long, default_value_t = 1500)]
    max_steps: u32,
    /// TCP metres per hand metre.
    #[arg(long, default_value_t = 1.0)]
    position_scale: f64,
    /// LeRobot format: v3.0 or v2.1.
    #[arg(long, value_parser = super::common::named::<DatasetFormat>(), default_value = "v3.0")]
    format: DatasetFormat,
    /// websocket: fovea's page and bot (JPEG over the WebSocket); webrtc: also the original
    /// headset app's link (VP8 tracks with frame-id trailers, the `control` data channel;
    /// signalling at GET /webrtc/offer and POST /webrtc/answer).
    #[arg(long, default_value = "websocket")]
    transport: Transport,
    /// WebRTC: target bit rate of each eye's VP8 stream, kbit/s.
    #[arg(long, default_value_t = 500)]
    bitrate_kbps: u32,
    /// WebRTC on real networks: a STUN server (`stun:HOST[:PORT]`, repeatable) to learn this
    /// host's public address from, offered beside the host candidate (default: none).
    #[arg(long)]
    stun: Vec<String>,
    #[command(flatten)]
    firestore: FirestoreArgs,
}

/// The original's signalling through a Firestore document (the shipped headset app reads its
/// offer there).
#[derive(Args)]
pub struct FirestoreArgs {
    /// WebRTC: also signal through the Firestore document PROJECT/PASSWORD/ROBOT_ID, as the
    /// original (the app's project id, password and robot id).
    #[arg(long, value_name = "PROJECT/PASSWORD/ROBOT_ID")]
    firestore: Option<String>,
    /// The Firestore service (another URL for a local stand-in).
    #[arg(long, default_value = "https://firestore.googleapis.com")]
    firestore_url: String,
    /// An OAuth access token for fovea's writes, where the project's rules require one.
    #[arg(long)]
    firestore_token: Option<String>,
}

impl FirestoreArgs {
    fn config(&self) -> Result<Option<FirestoreConfig>> {
        let Some(spec) = &self.firestore else { return Ok(None) };
        Ok(Some(FirestoreConfig {
            base_url: self.firestore_url.clone(),
            bearer: self.firestore_token.clone(),
            ..FirestoreConfig::parse(spec)?
        }))
    }
}

/// Arguments of `fovea teleop bot`.
#[derive(Args)]
pub struct BotArgs {
    #[command(flatten)]
    server: ServerAddressArgs,
    /// Episodes to get saved.
    #[arg(long, default_value_t = 1)]
    episodes: u64,
    /// websocket (fovea's protocol) or webrtc (the headset app's link: the server must run
    /// with --transport webrtc).
    #[arg(long, default_value = "websocket")]
    transport: Transport,
    /// WebRTC: take the offer from the server's Firestore document and answer there, as the
    /// headset app does.
    #[command(flatten)]
    firestore: FirestoreArgs,
}

/// Runs a `fovea teleop` subcommand.
pub fn run(cmd: TeleopCommand) -> Result<()> {
    match cmd {
        TeleopCommand::Serve(a) => serve(&a),
        TeleopCommand::Bot(a) => bot(&a),
        TeleopCommand::Fuzz(a) => fuzz(&a),
    }
}

fn serve(a: &ServeArgs) -> Result<()> {
    let firestore = a.firestore.config()?;
    if firestore.is_some() && a.transport != Transport::WebRtc {
        anyhow::bail!("--firestore signals for the WebRTC link: add --transport webrtc");
    }
    let session = SessionConfig {
        task: a.task,
        variant: a.task_variant,
        out: a.out.clone(),
        image_size: (a.width, a.height),
        jpeg_quality: a.jpeg_quality,
        keep_failed: a.keep_failed,
        seed_start: a.seed_start,
        max_steps: Some(a.max_steps),
        format: a.format,
        mapping: fovea_teleop::mapping::MappingConfig { position_scale: a.position_scale },
    };
    let config = ServeConfig {
        session,
        addr: SocketAddr::new(a.host, a.port),
        token: a.token.clone(),
        fps: a.fps,
        lockstep: a.lockstep,
        stop_after_episodes: a.episodes,
        webrtc: (a.transport == Transport::WebRtc).then(|| LinkConfig {
            fps: a.fps,
            bitrate_kbps: a.bitrate_kbps,
            stun: a.stun.clone(),
            firestore: firestore.clone(),
            ..LinkConfig::default()
        }),
    };
    let server = Server::start(config)
        .with_context(|| format!("starting the teleop server for {}", a.out.display()))?;
    let addr = server.addr();
    let query = token_query(a.token.as_deref());
    // Scripts and tests read this line for the port.
    println!("listening on {addr}");
    println!("open http://{addr}/{query} in a browser (desktop, or a headset's browser for WebXR)");
    if let Some(f) = &firestore {
        println!("WebRTC: offers also go to the Firestore document {} at {}", f.name(), f.base_url);
    }
    if a.transport == Transport::WebRtc {
        println!("WebRTC: the headset gets its offer at http://{addr}/webrtc/offer{query} and posts its answer to /webrtc/answer; in a browser: http://{addr}/webrtc.html{query}");
    }
    println!("recording into {} (Ctrl-C stops; only saved episodes are written)", a.out.display());
    println!("{}", server.wait()?);
    Ok(())
}

fn bot(a: &BotArgs) -> Result<()> {
    let config = BotConfig {
        token: a.server.token.clone(),
        transport: a.transport,
        firestore: a.firestore.config()?,
        ..BotConfig::new(&a.server.host, a.server.port, a.episodes)
    };
    let summary = run_bot(&config, |index, latency| {
        println!(
            "saved episode {index}: round trip mean {:.1} ms, p95 {:.1} ms, max {:.1} ms over {} frames",
            latency.mean_ms, latency.p95_ms, latency.max_ms, latency.count
        );
    })?;
    println!("{summary}");
    if summary.saved < a.episodes {
        anyhow::bail!("only {} of {} episodes were saved", summary.saved, a.episodes);
    }
    Ok(())
}

fn fuzz(a: &FuzzArgs) -> Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        anyhow::bail!("--seconds must be a positive number");
    }
    let config = fovea_teleop::fuzz::FuzzConfig {
        url: ws_url(&format!("{}:{}", a.server.host, a.server.port), a.server.token.as_deref()),
        messages: a.messages,
        max_duration: std::time::Duration::from_secs_f64(a.seconds),
        seed: a.seed,
    };
    println!("{}", fovea_teleop::fuzz::run_fuzz(&config)?);
    Ok(())
}
