//! A hostile client for robustness checks: floods the server with mutated, malformed,
//! oversize and binary messages (and some valid controls), as `fovea teleop fuzz` and
//! `bench/run_teleop_fuzz.sh` do. The server must answer with errors, stay up, and serve the
//! next operator as fast as before.

use crate::bot::idle_control;
use crate::protocol::{ClientMessage, GazeSource, ServerMessage, PROTOCOL_VERSION};
use crate::TeleopError;
use futures_util::{SinkExt, StreamExt};
use rand::{Rng, SeedableRng};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// Settings of a flood.
#[derive(Clone, Debug)]
pub struct FuzzConfig {
    /// `ws://HOST:PORT/ws`.
    pub url: String,
    /// Messages to send at most.
    pub messages: u64,
    /// Stop sending after this long.
    pub max_duration: Duration,
    /// Seed of the mutations.
    pub seed: u64,
}

/// What a flood did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FuzzSummary {
    /// Messages sent.
    pub sent: u64,
    /// Of them, valid control messages.
    pub valid_controls: u64,
    /// Error replies received (one reply may sum up several rejections).
    pub errors_received: u64,
    /// The server closed the connection.
    pub closed_by_server: bool,
    /// Seconds spent sending.
    pub elapsed_s: f64,
}

impl std::fmt::Display for FuzzSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "fuzz: sent {} messages ({} valid controls) in {:.1} s = {:.0}/s; {} error replies; connection {}",
            self.sent,
            self.valid_controls,
            self.elapsed_s,
            self.sent as f64 / self.elapsed_s.max(1e-9),
            self.errors_received,
            if self.closed_by_server { "closed by the server" } else { "stayed open" }
        )
    }
}

/// The `i`-th message of a flood: one of nine kinds, each from `rng`. `valid` is a valid
/// control message's JSON.
pub fn fuzz_message(i: u64, rng: &mut impl Rng, valid: &str) -> Message {
    match i % 9 {
        0 => Message::Text((0..rng.gen_range(0..200)).map(|_| rng.gen::<char>()).collect::<String>().into()),
        1 => Message::Text(valid[..rng.gen_range(0..valid.len())].to_string().into()),
        2 => {
            // One character of a valid message changed (the result may still be valid).
            let mut bytes = valid.as_bytes().to_vec();
            let k = rng.gen_range(0..bytes.len());
            bytes[k] = b"{}[]\":,0x-e9"[rng.gen_range(0..12)];
            Message::Text(String::from_utf8_lossy(&bytes).into_owned().into())
        }
        3 => Message::Binary((0..rng.gen_range(0..64)).map(|_| rng.gen::<u8>()).collect::<Vec<u8>>().into()),
        4 => Message::Text(format!("{{\"type\":\"command\",\"action\":\"{}\"}}", "x".repeat(20_000)).into()),
        5 => Message::Text(valid.replace("\"trigger\":0.0", "\"trigger\":7.0").into()),
        // Huge numbers, wrong types, deep nesting.
        6 => Message::Text(
            valid
                .replacen("0.0", ["1e999", "-1e308", "\"NaN\"", "null", "[]"][rng.gen_range(0..5)], 1)
                .into(),
        ),
        7 => Message::Text(format!("{}{}", "[".repeat(rng.gen_range(100..5000)), "]".repeat(10)).into()),
        _ => Message::Text(valid.to_string().into()),
    }
}

/// Floods the server at `config.url` from one connection, reading its replies as they come.
pub fn run_fuzz(config: &FuzzConfig) -> Result<FuzzSummary, TeleopError> {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| TeleopError::Network(e.to_string()))?;
    runtime.block_on(fuzz(config))
}

async fn fuzz(config: &FuzzConfig) -> Result<FuzzSummary, TeleopError> {
    let net = |e: tokio_tungstenite::tungstenite::Error| TeleopError::Network(e.to_string());
    let (ws, _) = tokio_tungstenite::connect_async(config.url.as_str()).await.map_err(|e| {
        TeleopError::Network(format!("{}: {e} (is `fovea teleop serve` running?)", config.url))
    })?;
    let (mut sink, mut stream) = ws.split();
    let hello = ClientMessage::Hello {
        protocol: PROTOCOL_VERSION,
        client: "fovea-fuzz".into(),
        gaze_source: GazeSource::Mouse,
        stereo: true,
    };
    sink.send(Message::Text(serde_json::to_string(&hello).expect("serialisable").into()))
        .await
        .map_err(net)?;
    let reader = tokio::spawn(async move {
        let (mut errors, mut closed) = (0u64, false);
        while let Some(m) = stream.next().await {
            match m {
                Ok(Message::Text(t)) => {
                    if matches!(serde_json::from_str(t.as_str()), Ok(ServerMessage::Error { .. })) {
                        errors += 1;
                    }
                }
                Ok(Message::Close(_)) | Err(_) => {
                    closed = true;
                    break;
                }
                Ok(_) => {}
            }
        }
        (errors, closed)
    });
    let valid = serde_json::to_string(&ClientMessage::Control(Box::new(idle_control(false, None))))
        .expect("serialisable");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(config.seed);
    let mut summary = FuzzSummary::default();
    let started = Instant::now();
    while summary.sent < config.messages && started.elapsed() < config.max_duration {
        let message = fuzz_message(summary.sent, &mut rng, &valid);
        if matches!(&message, Message::Text(t) if t.as_str() == valid) {
            summary.valid_controls += 1;
        }
        if sink.send(message).await.is_err() {
            break;
        }
        summary.sent += 1;
    }
    summary.elapsed_s = started.elapsed().as_secs_f64();
    // Replies still in flight, then a clean close.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let _ = sink.close().await;
    let (errors, closed) = tokio::time::timeout(Duration::from_secs(5), reader)
        .await
        .ok()
        .and_then(Result::ok)
        .unwrap_or((0, true));
    summary.errors_received = errors;
    summary.closed_by_server =
        closed && summary.sent < config.messages && started.elapsed() < config.max_duration;
    Ok(summary)
}
