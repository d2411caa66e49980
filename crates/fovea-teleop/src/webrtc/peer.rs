//! The robot's side of one WebRTC connection, Sans-IO (str0m in RTP mode): fovea offers two
//! send-only VP8 tracks — left eye on the first m-line, right on the second, as the original —
//! and the `control` data channel; the headset answers. The caller moves datagrams and time
//! in and out ([`RobotPeer::receive`], [`RobotPeer::timeout`], [`RobotPeer::poll`]), so the same
//! code runs on a UDP socket and in the in-process test.
//!
//! Frames go out packetized by fovea ([`Vp8Packetizer`]) so that the frame id trails the last
//! payload exactly as §10 says, whatever str0m's own packetizer would do with it.

use super::rtp_vp8::Vp8Packetizer;
use super::vp8::EncodedFrame;
use crate::protocol::Eye;
use crate::TeleopError;
use std::net::SocketAddr;
use std::time::Instant;
use str0m::change::{SdpAnswer, SdpPendingOffer};
use str0m::channel::ChannelId;
use str0m::format::Codec;
use str0m::media::{Direction, MediaKind, Mid};
use str0m::net::{Protocol, Receive};
use str0m::rtp::RtpWrite;
use str0m::{Candidate, Event, IceConnectionState, Input, Output, Rtc};

/// The data channel's label, as the original's.
pub const CONTROL_CHANNEL: &str = "control";

/// How long ICE may stay disconnected before the connection counts as gone.
pub const ICE_GRACE: std::time::Duration = std::time::Duration::from_secs(5);

/// What the connection tells its driver.
#[derive(Debug, PartialEq)]
pub enum PeerEvent {
    /// ICE and DTLS are up: media flows from now on (send keyframes).
    Connected,
    /// The `control` channel opened.
    ControlOpen,
    /// A message on the `control` channel (the headset sends binary UTF-8 JSON).
    Control(Vec<u8>),
    /// The receiver lost a picture of this eye: send a keyframe.
    KeyframeRequest(Eye),
    /// The connection is gone: closed (DTLS, SCTP, the channel), or ICE disconnected for
    /// [`ICE_GRACE`] on end (a short loss of connectivity, a starved thread on a loaded host,
    /// recovers by itself, as in browsers).
    Disconnected,
}

/// What to do next.
#[derive(Debug)]
pub enum PeerOutput {
    /// Send `contents` from `source` to `destination` (UDP).
    Transmit {
        /// Local address.
        source: SocketAddr,
        /// Remote address.
        destination: SocketAddr,
        /// The datagram.
        contents: Vec<u8>,
    },
    /// Something happened.
    Event(PeerEvent),
    /// Nothing more until this instant (then call [`RobotPeer::timeout`]) or new input.
    Timeout(Instant),
}

/// Random starting points of picture ids and sequence numbers (RFC 3550 §5.1 advises them):
/// the process's hash seed, drawn fresh for each connection.
pub(crate) fn random_start() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    std::collections::hash_map::RandomState::new().build_hasher().finish()
}

pub(crate) fn rtc_error(what: &str, e: impl std::fmt::Display) -> TeleopError {
    TeleopError::Network(format!("WebRTC {what}: {e}"))
}

/// One connection to one headset.
pub struct RobotPeer {
    rtc: Rtc,
    pending: Option<SdpPendingOffer>,
    /// m-lines of the left and right eye.
    mids: [Mid; 2],
    channel: ChannelId,
    channel_open: bool,
    packetizers: [Vp8Packetizer; 2],
    /// Next RTP sequence number of each eye.
    sequence: [u64; 2],
    connected: bool,
    closed: bool,
    /// Since when ICE reports the peer unreachable (None: reachable).
    ice_lost_since: Option<Instant>,
    /// ICE stayed lost past the grace: [`PeerEvent::Disconnected`] is due.
    lost: bool,
}

impl RobotPeer {
    /// A connection that offers the two eyes and the control channel, reachable at the `local`
    /// UDP addresses (host candidates) and at `reflexive` ones (what a STUN server saw of a
    /// local address: (mapped, base)). Returns it and the offer's SDP.
    pub fn offer(
        now: Instant,
        local: &[SocketAddr],
        reflexive: &[(SocketAddr, SocketAddr)],
    ) -> Result<(Self, String), TeleopError> {
        if local.is_empty() {
            return Err(TeleopError::Config("a WebRTC offer needs at least one local address".into()));
        }
        let mut rtc = Rtc::builder().set_rtp_mode(true).clear_codecs().enable_vp8(true).build(now);
        for &addr in local {
            let candidate = Candidate::host(addr, "udp").map_err(|e| rtc_error("host candidate", e))?;
            rtc.add_local_candidate(candidate);
        }
        for &(mapped, base) in reflexive {
            let candidate = Candidate::server_reflexive(mapped, base, "udp")
                .map_err(|e| rtc_error("server-reflexive candidate", e))?;
            rtc.add_local_candidate(candidate);
        }
        let mut change = rtc.sdp_api();
        let stream = Some("fovea".to_string());
        let left = change.add_media(
            MediaKind::Video,
            Direction::SendOnly,
            stream.clone(),
            Some("zed_cam_left".into()),
            None,
        );
        let right = change.add_media(
            MediaKind::Video,
            Direction::SendOnly,
            stream,
            Some("zed_cam_right".into()),
            None,
        );
        let channel = change.add_channel(CONTROL_CHANNEL.into());
        let (offer, pending) = change.apply().ok_or_else(|| rtc_error("offer", "nothing to offer"))?;
        let sdp = offer.to_sdp_string();
        let start = random_start();
        let first = start as u16;
        let peer = RobotPeer {
            rtc,
            pending: Some(pending),
            mids: [left, right],
            channel,
            channel_open: false,
            packetizers: [Vp8Packetizer::new(first), Vp8Packetizer::new(first.wrapping_add(0x4000))],
            sequence: [(start >> 16) & 0xffff, (start >> 32) & 0xffff],
            connected: false,
            closed: false,
            ice_lost_since: None,
            lost: false,
        };
        Ok((peer, sdp))
    }

    /// Takes the headset's answer (its SDP text). An answer without candidates is fine: the
    /// headset's address is learnt from its connectivity checks.
    pub fn accept_answer(&mut self, sdp: &str) -> Result<(), TeleopError> {
        let pending = self
            .pending
            .take()
            .ok_or_else(|| TeleopError::Config("this offer was already answered".into()))?;
        let answer = SdpAnswer::from_sdp_string(sdp).map_err(|e| rtc_error("answer SDP", e))?;
        self.rtc.sdp_api().accept_answer(pending, answer).map_err(|e| rtc_error("answer", e))
    }

    /// Whether media can flow.
    pub fn is_connected(&self) -> bool {
        self.connected && !self.closed
    }

    /// Whether the control channel is open.
    pub fn control_open(&self) -> bool {
        self.channel_open
    }

    /// Sends one eye's encoded frame with its frame id at RTP time `rtp_time` (90 kHz; both
    /// eyes of a tick share it). Returns the packets written (0 before the connection is up).
    pub fn send_frame(
        &mut self,
        eye: Eye,
        frame_id: u32,
        frame: &EncodedFrame,
        rtp_time: u32,
        now: Instant,
    ) -> Result<usize, TeleopError> {
        if !self.is_connected() {
            return Ok(0);
        }
        let i = eye as usize;
        let pt = self
            .rtc
            .codec_config()
            .find(|p| p.spec().codec == Codec::Vp8)
            .map(|p| p.pt())
            .ok_or_else(|| rtc_error("send", "VP8 was not negotiated"))?;
        let payloads = self.packetizers[i].packetize(&frame.data, frame_id);
        let count = payloads.len();
        let mut api = self.rtc.direct_api();
        let stream = api
            .stream_tx_by_mid(self.mids[i], None)
            .ok_or_else(|| rtc_error("send", "the headset did not accept this eye's track"))?;
        for (k, payload) in payloads.into_iter().enumerate() {
            let seq = self.sequence[i];
            self.sequence[i] += 1;
            stream.write_rtp(
                RtpWrite::new(pt, seq.into(), rtp_time, now, payload).marker(k + 1 == count).nackable(true),
            );
        }
        Ok(count)
    }

    /// Sends a text message on the control channel (the feedback JSON). False while the
    /// channel is not open or its buffer is full (the next feedback replaces it).
    pub fn send_control(&mut self, text: &str) -> Result<bool, TeleopError> {
        if !self.channel_open {
            return Ok(false);
        }
        match self.rtc.channel(self.channel) {
            Some(mut channel) => {
                channel.write(false, text.as_bytes()).map_err(|e| rtc_error("control channel", e))
            }
            None => Ok(false),
        }
    }

    /// Bytes of control messages not yet handed to the network (0 once all went out).
    pub fn control_buffered(&mut self) -> usize {
        self.rtc.channel(self.channel).map_or(0, |mut c| c.buffered_amount())
    }

    /// A datagram from the network.
    pub fn receive(
        &mut self,
        now: Instant,
        source: SocketAddr,
        destination: SocketAddr,
        contents: &[u8],
    ) -> Result<(), TeleopError> {
        let contents = contents.try_into().map_err(|e| rtc_error("datagram", e))?;
        // Every datagram on the connection's socket is its own (one peer per socket), so
        // none is filtered by `Rtc::accepts`, which refuses DTLS from a pair not yet nominated.
        let input = Input::Receive(now, Receive { proto: Protocol::Udp, source, destination, contents });
        self.rtc.handle_input(input).map_err(|e| rtc_error("input", e))
    }

    /// Time passed.
    pub fn timeout(&mut self, now: Instant) -> Result<(), TeleopError> {
        if self.ice_lost_since.is_some_and(|t| now.duration_since(t) > ICE_GRACE) {
            self.ice_lost_since = None;
            self.closed = true;
            self.lost = true;
        }
        self.rtc.handle_input(Input::Timeout(now)).map_err(|e| rtc_error("timeout", e))
    }

    /// The next thing to do.
    pub fn poll(&mut self) -> Result<PeerOutput, TeleopError> {
        if std::mem::take(&mut self.lost) {
            return Ok(PeerOutput::Event(PeerEvent::Disconnected));
        }
        loop {
            let output = match self.rtc.poll_output() {
                Ok(o) => o,
                Err(e) if self.closed => return Err(rtc_error("closed", e)),
                Err(e) => return Err(rtc_error("output", e)),
            };
            let event = match output {
                Output::Timeout(t) => return Ok(PeerOutput::Timeout(t)),
                Output::Transmit(t) => {
                    return Ok(PeerOutput::Transmit {
                        source: t.source,
                        destination: t.destination,
                        contents: t.contents.to_vec(),
                    })
                }
                Output::Event(e) => e,
            };
            let mapped = match event {
                Event::Connected => {
                    self.connected = true;
                    Some(PeerEvent::Connected)
                }
                Event::ChannelOpen(id, _) if id == self.channel => {
                    self.channel_open = true;
                    Some(PeerEvent::ControlOpen)
                }
                Event::ChannelData(d) if d.id == self.channel => Some(PeerEvent::Control(d.data)),
                Event::ChannelClose(id) if id == self.channel => {
                    self.channel_open = false;
                    self.closed = true;
                    Some(PeerEvent::Disconnected)
                }
                Event::KeyframeRequest(k) => self
                    .mids
                    .iter()
                    .position(|&m| m == k.mid)
                    .map(|i| PeerEvent::KeyframeRequest(if i == 0 { Eye::Left } else { Eye::Right })),
                Event::IceConnectionStateChange(IceConnectionState::Disconnected) => {
                    self.ice_lost_since.get_or_insert_with(Instant::now);
                    None
                }
                Event::IceConnectionStateChange(_) => {
                    self.ice_lost_since = None;
                    None
                }
                Event::Closed => {
                    let was = !self.closed;
                    self.closed = true;
                    was.then_some(PeerEvent::Disconnected)
                }
                _ => None,
            };
            if let Some(e) = mapped {
                return Ok(PeerOutput::Event(e));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::webrtc::rtp_vp8::split_frame_id;
    use crate::webrtc::vp8::{Vp8Config, Vp8Decoder, Vp8Encoder};
    use std::time::Duration;
    use str0m::change::SdpOffer;

    /// A receiving peer of str0m's own (frame mode: it reassembles frames from RTP, as a
    /// browser does before its encoded-frame transform), answering as the headset does.
    struct Headset {
        rtc: Rtc,
        frames: Vec<(Mid, Vec<u8>)>,
        control: Vec<Vec<u8>>,
        channel: Option<ChannelId>,
    }

    fn robot_addr() -> SocketAddr {
        "10.0.0.1:5000".parse().unwrap()
    }

    fn headset_addr() -> SocketAddr {
        "10.0.0.2:6000".parse().unwrap()
    }

    /// Moves datagrams both ways and advances time until `done` or 5 s of simulated time.
    fn run(
        robot: &mut RobotPeer,
        headset: &mut Headset,
        now: &mut Instant,
        events: &mut Vec<PeerEvent>,
        done: impl Fn(&RobotPeer, &Headset, &[PeerEvent]) -> bool,
    ) {
        let end = *now + Duration::from_secs(5);
        while *now < end {
            if done(robot, headset, events) {
                return;
            }
            let mut next = end;
            loop {
                match robot.poll().unwrap() {
                    PeerOutput::Transmit { source, destination, contents } => {
                        assert_eq!(destination, headset_addr());
                        let input = Input::Receive(
                            *now,
                            Receive {
                                proto: Protocol::Udp,
                                source,
                                destination,
                                contents: contents.as_slice().try_into().unwrap(),
                            },
                        );
                        headset.rtc.handle_input(input).unwrap();
                    }
                    PeerOutput::Event(e) => events.push(e),
                    PeerOutput::Timeout(t) => {
                        next = next.min(t);
                        break;
                    }
                }
            }
            loop {
                match headset.rtc.poll_output().unwrap() {
                    Output::Transmit(t) => robot.receive(*now, t.source, t.destination, &t.contents).unwrap(),
                    Output::Event(Event::MediaData(d)) => headset.frames.push((d.mid, d.data.to_vec())),
                    Output::Event(Event::ChannelData(d)) => headset.control.push(d.data),
                    Output::Event(Event::ChannelOpen(id, _)) => headset.channel = Some(id),
                    Output::Event(_) => {}
                    Output::Timeout(t) => {
                        next = next.min(t);
                        break;
                    }
                }
            }
            *now = next.max(*now + Duration::from_millis(1));
            robot.timeout(*now).unwrap();
            headset.rtc.handle_input(Input::Timeout(*now)).unwrap();
        }
        panic!("not done after 5 s: robot events {events:?}");
    }

    #[test]
    fn a_webrtc_receiver_gets_both_eyes_with_their_frame_ids_and_the_control_channel_works() {
        let mut now = Instant::now();
        let (mut robot, offer) = RobotPeer::offer(now, &[robot_addr()], &[]).unwrap();
        assert!(
            offer.contains("m=video") && offer.contains("VP8") && offer.contains("webrtc-datachannel"),
            "{offer}"
        );
        assert_eq!(offer.matches("m=video").count(), 2);

        // The headset answers; its answer carries no candidates (the robot learns it from its checks).
        let mut rtc = Rtc::builder().build(now);
        rtc.add_local_candidate(Candidate::host(headset_addr(), "udp").unwrap());
        let answer = rtc.sdp_api().accept_offer(SdpOffer::from_sdp_string(&offer).unwrap()).unwrap();
        let answer_sdp: String = answer
            .to_sdp_string()
            .lines()
            .filter(|l| !l.starts_with("a=candidate"))
            .map(|l| format!("{l}\r\n"))
            .collect();
        robot.accept_answer(&answer_sdp).unwrap();
        assert!(robot.accept_answer(&answer_sdp).is_err(), "one answer per offer");
        let mut headset = Headset { rtc, frames: vec![], control: vec![], channel: None };
        let mut events = vec![];
        run(&mut robot, &mut headset, &mut now, &mut events, |r, h, _| {
            r.is_connected() && r.control_open() && h.channel.is_some()
        });
        assert!(
            events.contains(&PeerEvent::Connected) && events.contains(&PeerEvent::ControlOpen),
            "{events:?}"
        );

        // Three ticks of both eyes: the receiver reassembles `VP8 ‖ id` and the VP8 decodes.
        let mut encoders = [
            Vp8Encoder::new(Vp8Config::new(64, 48)).unwrap(),
            Vp8Encoder::new(Vp8Config::new(64, 48)).unwrap(),
        ];
        for (tick, id) in [101u32, 102, 103].into_iter().enumerate() {
            for (eye, encoder) in [Eye::Left, Eye::Right].into_iter().zip(&mut encoders) {
                let rgb = vec![(40 * tick + 60 * eye as usize) as u8; 64 * 48 * 3];
                let frame = encoder.encode(&rgb, tick as i64 * 3600, 3600, tick == 0).unwrap().unwrap();
                assert!(robot.send_frame(eye, id, &frame, tick as u32 * 3600, now).unwrap() >= 1);
            }
        }
        run(&mut robot, &mut headset, &mut now, &mut events, |_, h, _| h.frames.len() == 6);
        let mut decoders = [Vp8Decoder::new().unwrap(), Vp8Decoder::new().unwrap()];
        let mut ids = [vec![], vec![]];
        for (mid, data) in &headset.frames {
            let eye = robot.mids.iter().position(|m| m == mid).expect("one of the two eyes");
            let (vp8, id) = split_frame_id(data).unwrap();
            ids[eye].push(id);
            let picture =
                decoders[eye].decode(vp8).unwrap().expect("the bitstream decodes after the trailer is cut");
            assert_eq!((picture.width, picture.height), (64, 48));
        }
        assert_eq!(ids, [vec![101, 102, 103], vec![101, 102, 103]], "the frame ids, in order, per eye");

        // Control both ways: the headset's binary JSON arrives, fovea's text feedback too.
        let channel = headset.channel.unwrap();
        headset.rtc.channel(channel).unwrap().write(true, br#"{"LeftTimestamp":101}"#).unwrap();
        run(&mut robot, &mut headset, &mut now, &mut events, |_, _, e| {
            e.iter().any(|e| matches!(e, PeerEvent::Control(_)))
        });
        assert!(events.contains(&PeerEvent::Control(br#"{"LeftTimestamp":101}"#.to_vec())));
        assert!(robot.send_control(r#"{"info":"Episode 0"}"#).unwrap());
        run(&mut robot, &mut headset, &mut now, &mut events, |_, h, _| !h.control.is_empty());
        assert_eq!(headset.control, vec![br#"{"info":"Episode 0"}"#.to_vec()]);
    }
}
