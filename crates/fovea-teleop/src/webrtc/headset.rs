//! The original headset app's messages on the `control` data channel (the AV-ALOHA Unity app;
//! shared/AV-ALOHA.md §10, docs/research/webrtc-link.md §1.4): what it sends ([`HeadsetData`],
//! Unity `JsonUtility` output as binary UTF-8, about 20 Hz) and what it reads back
//! ([`HeadsetFeedback`], text, 10 Hz), with the original's key names; and the adapter from the
//! former to fovea's [`Control`] (poses from Unity's left-handed frame into fovea's client
//! frame, button levels into engage, save and redo).
//!
//! Mapping (fovea's clutch, the original's buttons): hold **A** (right `ButtonOne`) to drive
//! and record; releasing it pauses; **X** (left `ButtonOne`) saves, **Y** (left `ButtonTwo`)
//! redoes, each on the press (the app sends levels); triggers close the grippers; the eye
//! pixels are gaze, `LeftTimestamp`/`RightTimestamp` the frames they were seen on.

use crate::mapping::{world_to_xr_position, world_to_xr_quat};
use crate::protocol::MAX_CLIENT_MESSAGE_BYTES;
use crate::protocol::{
    check_control, Command, Control, Controller, Displayed, EpisodeState, Feedback, Gaze, Pose,
    ProtocolError, ServerMessage, WorldPose,
};
use serde::{Deserialize, Serialize};

/// A 2-vector as Unity writes it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct V2 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
}

/// A 3-vector as Unity writes it (metres, Unity's left-handed frame: x right, y up, z forward).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct V3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// A quaternion as Unity writes it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Q4 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// Headset → robot: one sample of the headset, both controllers and both eyes. Every key is
/// required (the original drops a message that lacks one); unknown keys are ignored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "PascalCase")]
#[allow(missing_docs)]
pub struct HeadsetData {
    pub h_position: V3,
    pub h_rotation: Q4,
    pub l_position: V3,
    pub l_rotation: Q4,
    pub l_thumbstick: V2,
    pub l_index_trigger: f64,
    pub l_hand_trigger: f64,
    /// X.
    pub l_button_one: bool,
    /// Y.
    pub l_button_two: bool,
    pub l_button_thumbstick: bool,
    pub r_position: V3,
    pub r_rotation: Q4,
    pub r_thumbstick: V2,
    pub r_index_trigger: f64,
    pub r_hand_trigger: f64,
    /// A.
    pub r_button_one: bool,
    /// B.
    pub r_button_two: bool,
    pub r_button_thumbstick: bool,
    /// Gaze pixel of the left eye in the received left image (origin top-left, y down;
    /// exactly (0, 0) when the eye ray misses).
    pub l_eye_pixel: V2,
    /// Right eye, in the right image.
    pub r_eye_pixel: V2,
    /// Id of the last left frame the app received (0: none yet).
    pub left_timestamp: u32,
    /// Right.
    pub right_timestamp: u32,
}

/// Robot → headset, 10 Hz: whether the operator's poses match the arms', the text to show, and
/// the arms' poses in Unity's frame (the app draws a ghost arm where they differ). fovea may
/// add keys the app ignores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "camelCase")]
#[allow(missing_docs)]
pub struct HeadsetFeedback {
    pub head_out_of_sync: bool,
    pub left_out_of_sync: bool,
    pub right_out_of_sync: bool,
    pub info: String,
    pub left_arm_position: [f64; 3],
    /// Quaternion x, y, z, w.
    pub left_arm_rotation: [f64; 4],
    pub right_arm_position: [f64; 3],
    pub right_arm_rotation: [f64; 4],
    pub middle_arm_position: [f64; 3],
    pub middle_arm_rotation: [f64; 4],
}

/// One message of fovea on the control channel: the original's feedback keys, which the app
/// reads, and fovea's own [`ServerMessage`] under `fovea`, which the app ignores (Unity's
/// `JsonUtility` skips unknown keys) and fovea's bot and page read: the welcome, each episode,
/// the periodic feedback with the robot's state, saves and errors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotMessage {
    /// What the original sent.
    #[serde(flatten)]
    pub feedback: HeadsetFeedback,
    /// fovea's message.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fovea: Option<ServerMessage>,
}

impl HeadsetFeedback {
    /// Before any feedback: nothing out of sync, the arms at the origin.
    pub fn initial(info: String) -> Self {
        let (origin, identity) = ([0.0; 3], [0.0, 0.0, 0.0, 1.0]);
        HeadsetFeedback {
            head_out_of_sync: false,
            left_out_of_sync: false,
            right_out_of_sync: false,
            info,
            left_arm_position: origin,
            left_arm_rotation: identity,
            right_arm_position: origin,
            right_arm_rotation: identity,
            middle_arm_position: origin,
            middle_arm_rotation: identity,
        }
    }

    /// The app's view of fovea's feedback. fovea's mapping is a clutch (the poses at engage
    /// are the anchor), so the operator's hands are in sync with the arms by construction:
    /// `left/rightOutOfSync` stay false, and `headOutOfSync` says that the display lags (an eye
    /// more than [`crate::session::MAX_FRAMES_BEHIND`] frames behind), which is what an
    /// operator of fovea must fix. The arm poses are the grippers' and the camera's world
    /// poses in Unity's axes. `top_stage`: the task's highest reward.
    pub fn from_feedback(f: &Feedback, top_stage: u8) -> Self {
        let (lp, lq) = world_to_unity(&f.end_effectors.left);
        let (rp, rq) = world_to_unity(&f.end_effectors.right);
        let (mp, mq) = world_to_unity(&f.end_effectors.camera);
        HeadsetFeedback {
            head_out_of_sync: f.out_of_sync_left || f.out_of_sync_right,
            left_out_of_sync: false,
            right_out_of_sync: false,
            info: operator_info(f, top_stage),
            left_arm_position: lp,
            left_arm_rotation: lq,
            right_arm_position: rp,
            right_arm_rotation: rq,
            middle_arm_position: mp,
            middle_arm_rotation: mq,
        }
    }
}

/// The line the app shows, in the original's words where it had them ("Episode 3, Step: 00042").
pub fn operator_info(f: &Feedback, top_stage: u8) -> String {
    let i = f.episode_index;
    match f.state {
        EpisodeState::Waiting => format!("Episode {i}. Hold A to start."),
        EpisodeState::Running => format!("Episode {i}, Step: {:05}", f.step),
        EpisodeState::Paused => format!("Episode {i} paused at step {}. Hold A to continue.", f.step),
        EpisodeState::Done if f.max_reward >= top_stage => {
            format!("Episode {i} completed. Press X to save or Y to redo.")
        }
        EpisodeState::Done => {
            format!("Episode {i} ended at stage {}/{top_stage}. Press Y to redo.", f.max_reward)
        }
    }
}

/// A world pose (`[w, x, y, z]`) in Unity's axes, quaternion `[x, y, z, w]`.
fn world_to_unity(pose: &WorldPose) -> ([f64; 3], [f64; 4]) {
    let client = Pose {
        position: world_to_xr_position(pose.position),
        orientation: world_to_xr_quat(pose.orientation),
    };
    client_to_unity(&client)
}

/// Parses one message of the app (binary UTF-8, or text), with the WebSocket path's size limit.
pub fn parse_headset_data(bytes: &[u8]) -> Result<HeadsetData, ProtocolError> {
    if bytes.len() > MAX_CLIENT_MESSAGE_BYTES {
        return Err(ProtocolError::TooLarge(bytes.len()));
    }
    let text = std::str::from_utf8(bytes)
        .map_err(|_| ProtocolError::Malformed("a headset message must be UTF-8 JSON".into()))?;
    serde_json::from_str(text)
        .map_err(|e| ProtocolError::Malformed(format!("not the headset's HeadsetData: {e}")))
}

/// Unity's left-handed pose → fovea's client frame (right-handed, as WebXR's: x right, y up,
/// −z forward): the z axis mirrored, p = (x, y, −z), q = (−qx, −qy, qz, qw). Its own inverse.
pub fn unity_to_client(position: V3, rotation: Q4) -> Pose {
    Pose {
        position: [position.x, position.y, -position.z],
        orientation: [-rotation.x, -rotation.y, rotation.z, rotation.w],
    }
}

/// fovea's client frame → Unity's (the same mirror).
pub fn client_to_unity(pose: &Pose) -> ([f64; 3], [f64; 4]) {
    let [x, y, z] = pose.position;
    let [qx, qy, qz, qw] = pose.orientation;
    ([x, y, -z], [-qx, -qy, qz, qw])
}

impl HeadsetData {
    /// What the app would send for `control` (the inverse of [`HeadsetButtons::control`]):
    /// fovea's bot speaks the link so. `save` and `redo` hold X and Y down in this sample.
    pub fn from_control(control: &Control, save: bool, redo: bool) -> Self {
        let unity = |pose: &Pose| {
            let ([x, y, z], [qx, qy, qz, qw]) = client_to_unity(pose);
            (V3 { x, y, z }, Q4 { x: qx, y: qy, z: qz, w: qw })
        };
        let (h_position, h_rotation) = unity(&control.head);
        let (l_position, l_rotation) = unity(&control.left.pose);
        let (r_position, r_rotation) = unity(&control.right.pose);
        let stick = |c: &Controller| V2 { x: c.thumbstick[0], y: c.thumbstick[1] };
        let button = |c: &Controller, k: usize| c.buttons.get(k).copied().unwrap_or(false);
        // The app's miss value and "no frame yet".
        let pixel = |p: Option<[f64; 2]>| p.map_or(V2 { x: 0.0, y: 0.0 }, |[x, y]| V2 { x, y });
        HeadsetData {
            h_position,
            h_rotation,
            l_position,
            l_rotation,
            l_thumbstick: stick(&control.left),
            l_index_trigger: control.left.trigger,
            l_hand_trigger: control.left.grip,
            l_button_one: save,
            l_button_two: redo,
            l_button_thumbstick: button(&control.left, 2),
            r_position,
            r_rotation,
            r_thumbstick: stick(&control.right),
            r_index_trigger: control.right.trigger,
            r_hand_trigger: control.right.grip,
            r_button_one: control.engaged,
            r_button_two: button(&control.right, 1),
            r_button_thumbstick: button(&control.right, 2),
            l_eye_pixel: pixel(control.gaze.left),
            r_eye_pixel: pixel(control.gaze.right),
            left_timestamp: control.displayed.left.unwrap_or(0),
            right_timestamp: control.displayed.right.unwrap_or(0),
        }
    }
}

/// The app's buttons are levels; save and redo happen on a press. One per connection.
#[derive(Clone, Debug, Default)]
pub struct HeadsetButtons {
    save_down: bool,
    redo_down: bool,
}

impl HeadsetButtons {
    /// The control state of one sample, and the command a button press asks for. Checked as
    /// the WebSocket path checks controls (finite poses, unit quaternions, triggers in 0..=1).
    pub fn control(&mut self, d: &HeadsetData) -> Result<(Control, Option<Command>), ProtocolError> {
        let hand = |p: V3, q: Q4, stick: V2, trigger: f64, grip: f64, buttons: [bool; 3]| Controller {
            pose: unity_to_client(p, q),
            trigger,
            grip,
            thumbstick: [stick.x, stick.y],
            buttons: buttons.to_vec(),
        };
        let pixel = |p: V2| (p.x != 0.0 || p.y != 0.0).then_some([p.x, p.y]);
        let frame = |id: u32| (id != 0).then_some(id);
        let control = Control {
            engaged: d.r_button_one,
            head: unity_to_client(d.h_position, d.h_rotation),
            left: hand(
                d.l_position,
                d.l_rotation,
                d.l_thumbstick,
                d.l_index_trigger,
                d.l_hand_trigger,
                [d.l_button_one, d.l_button_two, d.l_button_thumbstick],
            ),
            right: hand(
                d.r_position,
                d.r_rotation,
                d.r_thumbstick,
                d.r_index_trigger,
                d.r_hand_trigger,
                [d.r_button_one, d.r_button_two, d.r_button_thumbstick],
            ),
            gaze: Gaze { left: pixel(d.l_eye_pixel), right: pixel(d.r_eye_pixel) },
            displayed: Displayed { left: frame(d.left_timestamp), right: frame(d.right_timestamp) },
            t_ms: None,
        };
        check_control(&control)?;
        let command = match (d.l_button_one && !self.save_down, d.l_button_two && !self.redo_down) {
            (true, _) => Some(Command::Save),
            (false, true) => Some(Command::Redo),
            _ => None,
        };
        (self.save_down, self.redo_down) = (d.l_button_one, d.l_button_two);
        Ok((control, command))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A message as the app's JsonUtility writes it: PascalCase keys in declaration order.
    const SAMPLE: &str = r#"{"HPosition":{"x":0.01,"y":1.62,"z":0.05},"HRotation":{"x":0.0,"y":0.6,"z":0.0,"w":0.8},"LPosition":{"x":-0.2,"y":1.1,"z":0.3},"LRotation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0},"LThumbstick":{"x":0.0,"y":0.5},"LIndexTrigger":0.25,"LHandTrigger":0.0,"LButtonOne":false,"LButtonTwo":false,"LButtonThumbstick":false,"RPosition":{"x":0.2,"y":1.1,"z":0.3},"RRotation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0},"RThumbstick":{"x":0.0,"y":0.0},"RIndexTrigger":1.0,"RHandTrigger":0.5,"RButtonOne":true,"RButtonTwo":false,"RButtonThumbstick":false,"LEyePixel":{"x":160.5,"y":120.0},"REyePixel":{"x":0.0,"y":0.0},"LeftTimestamp":42,"RightTimestamp":41}"#;

    #[test]
    fn the_apps_message_reads_into_a_control_by_hand() {
        let d = parse_headset_data(SAMPLE.as_bytes()).unwrap();
        let (c, command) = HeadsetButtons::default().control(&d).unwrap();
        assert!(c.engaged, "hold A engages");
        assert_eq!(command, None);
        // z mirrored: Unity forward (+z) is the client's −z; the head turned 74° about Unity's
        // up (y; q = (0, 0.6, 0, 0.8)) turns the other way in a right-handed frame.
        assert_eq!(c.head.position, [0.01, 1.62, -0.05]);
        assert_eq!(c.head.orientation, [-0.0, -0.6, 0.0, 0.8]);
        assert_eq!((c.left.trigger, c.right.trigger, c.right.grip), (0.25, 1.0, 0.5));
        assert_eq!(c.left.thumbstick, [0.0, 0.5]);
        assert_eq!(c.gaze, Gaze { left: Some([160.5, 120.0]), right: None }, "(0, 0) is a miss");
        assert_eq!(c.displayed, Displayed { left: Some(42), right: Some(41) });
        // The mirror is its own inverse.
        let (p, q) = client_to_unity(&c.head);
        assert_eq!((p, q), ([0.01, 1.62, 0.05], [0.0, 0.6, 0.0, 0.8]));
    }

    #[test]
    fn a_control_goes_to_the_apps_message_and_back() {
        let d = parse_headset_data(SAMPLE.as_bytes()).unwrap();
        let (c, _) = HeadsetButtons::default().control(&d).unwrap();
        let again = HeadsetData::from_control(&c, false, false);
        assert_eq!(again, d, "everything the app sends survives the round trip");
        let (back, _) = HeadsetButtons::default().control(&again).unwrap();
        assert_eq!(back, c);
        let pressed = HeadsetData::from_control(&c, true, false);
        assert!(pressed.l_button_one && !pressed.l_button_two);
    }

    #[test]
    fn save_and_redo_come_once_per_press() {
        let mut buttons = HeadsetButtons::default();
        let mut d = parse_headset_data(SAMPLE.as_bytes()).unwrap();
        d.l_button_one = true;
        assert_eq!(buttons.control(&d).unwrap().1, Some(Command::Save));
        assert_eq!(buttons.control(&d).unwrap().1, None, "held: no second save");
        d.l_button_one = false;
        d.l_button_two = true;
        assert_eq!(buttons.control(&d).unwrap().1, Some(Command::Redo));
        d.l_button_two = false;
        assert_eq!(buttons.control(&d).unwrap().1, None);
    }

    #[test]
    fn malformed_messages_are_refused_with_their_reason() {
        let missing = SAMPLE.replace(r#""RightTimestamp":41"#, r#""Other":1"#);
        let e = parse_headset_data(missing.as_bytes()).unwrap_err();
        assert!(e.to_string().contains("RightTimestamp"), "{e}");
        assert!(matches!(parse_headset_data(&[0xff, 0xfe]), Err(ProtocolError::Malformed(_))));
        let big = vec![b' '; MAX_CLIENT_MESSAGE_BYTES + 1];
        assert!(matches!(parse_headset_data(&big), Err(ProtocolError::TooLarge(_))));
        let mut d = parse_headset_data(SAMPLE.as_bytes()).unwrap();
        d.r_index_trigger = 1.5;
        assert!(HeadsetButtons::default().control(&d).unwrap_err().to_string().contains("trigger"));
        d.r_index_trigger = 1.0;
        d.h_rotation.w = 0.0;
        assert!(HeadsetButtons::default().control(&d).unwrap_err().to_string().contains("unit quaternion"));
        // Extra keys are ignored.
        let extra = SAMPLE.replacen('{', r#"{"Future":true,"#, 1);
        assert!(parse_headset_data(extra.as_bytes()).is_ok());
    }

    #[test]
    fn the_feedback_has_the_originals_ten_keys() {
        let f = HeadsetFeedback {
            head_out_of_sync: false,
            left_out_of_sync: true,
            right_out_of_sync: false,
            info: "Episode 3, Step: 00042".into(),
            left_arm_position: [0.0; 3],
            left_arm_rotation: [0.0, 0.0, 0.0, 1.0],
            right_arm_position: [0.0; 3],
            right_arm_rotation: [0.0, 0.0, 0.0, 1.0],
            middle_arm_position: [0.0; 3],
            middle_arm_rotation: [0.0, 0.0, 0.0, 1.0],
        };
        let v = serde_json::to_value(&f).unwrap();
        let mut keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "headOutOfSync",
                "info",
                "leftArmPosition",
                "leftArmRotation",
                "leftOutOfSync",
                "middleArmPosition",
                "middleArmRotation",
                "rightArmPosition",
                "rightArmRotation",
                "rightOutOfSync"
            ]
        );
    }
}
