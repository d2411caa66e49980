//! The headset's side of the WebRTC link, spoken as the original app speaks it: it answers
//! fovea's offer (str0m in frame mode, which reassembles each frame as a browser does before
//! its encoded-frame transform), reads each eye's frame id from the trailer, sends the app's
//! [`HeadsetData`] as binary messages on the `control` channel and reads fovea's
//! [`RobotMessage`]s. fovea's bot runs on it (`fovea teleop bot --transport webrtc`).

use super::{BotConfig, BotSummary, Brain, Reaction};
use crate::protocol::{Command, Control};
use crate::webrtc::headset::{HeadsetData, RobotMessage};
use crate::webrtc::peer::{rtc_error, ICE_GRACE};
use crate::webrtc::rtp_vp8::split_frame_id;
use crate::webrtc::signal::{fetch_offer, local_ip_towards, send_answer, video_mids};
use crate::TeleopError;
use std::net::{ToSocketAddrs, UdpSocket};
use std::time::{Duration, Instant};
use str0m::change::SdpOffer;
use str0m::channel::ChannelId;
use str0m::net::{Protocol, Receive};
use str0m::{Candidate, Event, IceConnectionState, Input, Output, Rtc};

/// Runs the bot's side of the protocol over the WebRTC link until `brain` has its episodes.
pub(crate) fn run_bot(config: &BotConfig, mut brain: Brain<'_>) -> Result<BotSummary, TeleopError> {
    let net = |what: &str, e: std::io::Error| TeleopError::Network(format!("{what}: {e}"));
    let token = config.token.as_ref().map(|t| format!("token={t}&")).unwrap_or_default();
    let client = format!("fovea-bot/{}", env!("CARGO_PKG_VERSION"));
    let offer = match &config.firestore {
        // As the app: the offer from the document (polled until there is one).
        Some(firestore) => {
            let since = Instant::now();
            loop {
                if let Some((sdp, kind)) = firestore.read()? {
                    if kind == "offer" {
                        break sdp;
                    }
                }
                if since.elapsed() > config.idle_timeout {
                    return Err(TeleopError::Network(format!(
                        "no offer in Firestore's {} in time",
                        firestore.name()
                    )));
                }
                std::thread::sleep(Duration::from_millis(200));
            }
        }
        None => fetch_offer(&config.server, &format!("?{token}client={client}&gaze_source=scripted"))?,
    };
    let mids = video_mids(&offer);
    if mids.len() != 2 {
        return Err(TeleopError::Network(format!(
            "the offer has {} video tracks, not the two eyes",
            mids.len()
        )));
    }
    let server = config
        .server
        .to_socket_addrs()
        .map_err(|e| net(&config.server, e))?
        .next()
        .ok_or_else(|| TeleopError::Network(format!("{} has no address", config.server)))?;
    let ip = local_ip_towards(server).map_err(|e| net("finding the local address", e))?;
    let socket = UdpSocket::bind((ip, 0)).map_err(|e| net("opening a UDP socket", e))?;
    let local = socket.local_addr().map_err(|e| net("the UDP socket", e))?;
    let mut rtc = Rtc::builder().build(Instant::now());
    rtc.add_local_candidate(Candidate::host(local, "udp").map_err(|e| rtc_error("candidate", e))?);
    let offer = SdpOffer::from_sdp_string(&offer).map_err(|e| rtc_error("offer SDP", e))?;
    let answer = rtc.sdp_api().accept_offer(offer).map_err(|e| rtc_error("answer", e))?;
    match &config.firestore {
        Some(firestore) => firestore.commit_answer_as_the_app(&answer.to_sdp_string())?,
        None => send_answer(&config.server, &config.token_query(), answer.to_sdp_string())?,
    }

    let mut channel: Option<ChannelId> = None;
    // The newest frame id of each eye, and its bytes; a frame is complete when both match.
    let mut newest: [Option<(u32, usize)>; 2] = [None, None];
    let mut answered: Option<u32> = None;
    let mut last: Option<Control> = None;
    let mut heard = Instant::now();
    let mut ice_lost_since: Option<Instant> = None;
    let mut buf = vec![0u8; 65536]; // a datagram cut short would never parse
    let send = |rtc: &mut Rtc, channel: Option<ChannelId>, data: &HeadsetData| -> Result<(), TeleopError> {
        let Some(mut ch) = channel.and_then(|id| rtc.channel(id)) else { return Ok(()) };
        let bytes = serde_json::to_vec(data).expect("serialisable");
        ch.write(true, &bytes).map(|_| ()).map_err(|e| rtc_error("control channel", e))
    };
    'link: loop {
        let deadline = loop {
            match rtc.poll_output().map_err(|e| rtc_error("output", e))? {
                Output::Timeout(t) => break t,
                Output::Transmit(t) => {
                    let _ = socket.send_to(&t.contents, t.destination);
                }
                Output::Event(Event::ChannelOpen(id, _)) => channel = Some(id),
                Output::Event(Event::ChannelData(d)) => {
                    heard = Instant::now();
                    let message: RobotMessage = serde_json::from_slice(&d.data).map_err(|e| {
                        TeleopError::Network(format!("the robot's control message is not fovea's: {e}"))
                    })?;
                    let Some(message) = message.fovea else { continue };
                    match brain.message(message)? {
                        Reaction::Nothing => {}
                        Reaction::Stop => break 'link,
                        // A press of X or Y: one sample with the button down; the next reply
                        // (at the next frame) has it up again.
                        Reaction::Send(command) => {
                            if let Some(control) = &last {
                                let (save, redo) = (command == Command::Save, command == Command::Redo);
                                send(&mut rtc, channel, &HeadsetData::from_control(control, save, redo))?;
                            }
                        }
                    }
                }
                Output::Event(Event::MediaData(d)) => {
                    heard = Instant::now();
                    let Some(eye) = mids.iter().position(|m| *m == d.mid.to_string()) else { continue };
                    let Some((_, id)) = split_frame_id(&d.data) else { continue };
                    newest[eye] = Some((id, d.data.len()));
                    if let [Some((l, lb)), Some((r, rb))] = newest {
                        if l == r && answered != Some(l) {
                            answered = Some(l);
                            if let Some(control) = brain.frame(l, lb + rb)? {
                                send(&mut rtc, channel, &HeadsetData::from_control(&control, false, false))?;
                                last = Some(control);
                            }
                        }
                    }
                }
                // A disconnect that lasts (not a moment of starvation on a loaded host) or a
                // closed channel ends the link.
                Output::Event(Event::IceConnectionStateChange(IceConnectionState::Disconnected)) => {
                    ice_lost_since.get_or_insert_with(Instant::now);
                }
                Output::Event(Event::IceConnectionStateChange(_)) => ice_lost_since = None,
                Output::Event(Event::ChannelClose(_)) => {
                    brain.error("the robot closed the control channel".into());
                    break 'link;
                }
                Output::Event(_) => {}
            }
        };
        if ice_lost_since.is_some_and(|t| t.elapsed() > ICE_GRACE) {
            brain.error(format!("the robot was unreachable for {} s", ICE_GRACE.as_secs()));
            break 'link;
        }
        if heard.elapsed() > brain.config().idle_timeout {
            return Err(TeleopError::Network(format!(
                "nothing from the server for {:?}",
                brain.config().idle_timeout
            )));
        }
        let wait = deadline
            .saturating_duration_since(Instant::now())
            .clamp(Duration::from_millis(1), Duration::from_millis(50));
        let _ = socket.set_read_timeout(Some(wait));
        let now = Instant::now();
        match socket.recv_from(&mut buf) {
            Ok((n, source)) => {
                brain.count_udp(n);
                let contents = buf[..n].try_into().map_err(|e| rtc_error("datagram", e))?;
                // One peer per socket: every datagram is its own (see RobotPeer::receive).
                let input = Input::Receive(
                    now,
                    Receive { proto: Protocol::Udp, source, destination: local, contents },
                );
                rtc.handle_input(input).map_err(|e| rtc_error("input", e))?;
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(net("the UDP socket", e)),
        }
        rtc.handle_input(Input::Timeout(Instant::now())).map_err(|e| rtc_error("timeout", e))?;
    }
    rtc.disconnect();
    Ok(brain.finish())
}
