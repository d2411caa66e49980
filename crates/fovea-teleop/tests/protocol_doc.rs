//! Every JSON example in docs/teleop-protocol.md parses as the message it shows: the document
//! a native client is written from cannot drift from the code.

use fovea_teleop::protocol::{parse_client_message, ServerMessage};
use fovea_teleop::session::TeleopEpisode;

#[test]
fn the_protocol_document_examples_are_valid_messages() {
    let doc = include_str!("../../../docs/teleop-protocol.md");
    let blocks: Vec<&str> = doc.split("```json").skip(1).map(|b| b.split("```").next().unwrap()).collect();
    let mut checked = 0;
    for block in blocks {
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
