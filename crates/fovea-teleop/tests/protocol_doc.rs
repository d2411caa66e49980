//! Every JSON example in docs/teleop-protocol.md parses as the message it shows: the document
//! a native client is written from cannot drift from the code.

use fovea_teleop::protocol::{parse_client_message, ServerMessage};
use fovea_teleop::session::TeleopEpisode;
use fovea_teleop::webrtc::headset::{parse_headset_data, HeadsetButtons, RobotMessage};

#[test]
fn the_protocol_document_examples_are_valid_messages() {
    let doc = include_str!("../../../docs/teleop-protocol.md");
    // (tag, body): "```json" blocks are fovea's messages, "```json headset" the app's
    // HeadsetData, "```json robot" what the server sends on the WebRTC control channel.
    let blocks: Vec<(&str, &str)> = doc
        .split("```json")
        .skip(1)
        .map(|b| b.split("```").next().unwrap().split_once('\n').unwrap())
        .collect();
    let mut checked = 0;
    for (tag, block) in blocks {
        match tag.trim() {
            "" => {}
            "headset" => {
                let data = parse_headset_data(block.as_bytes()).unwrap_or_else(|e| panic!("{e}: {block}"));
                HeadsetButtons::default().control(&data).unwrap_or_else(|e| panic!("{e}: {block}"));
                checked += 1;
                continue;
            }
            "robot" => {
                let m: RobotMessage = serde_json::from_str(block).unwrap_or_else(|e| panic!("{e}: {block}"));
                assert!(m.fovea.is_some(), "{block}");
                checked += 1;
                continue;
            }
            other => panic!("unknown block tag json {other}"),
        }
        for value in serde_json::Deserializer::from_str(block).into_iter::<serde_json::Value>() {
            let value = value.unwrap_or_else(|e| panic!("invalid JSON in the document: {e}\n{block}"));
            let text = value.to_string();
            match value["type"].as_str() {
                Some("hello" | "control" | "command") => {
                    parse_client_message(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
                }
                Some(_) => {
                    serde_json::from_str::<ServerMessage>(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
                }
                None => {
                    serde_json::from_str::<TeleopEpisode>(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} examples found");
}
