//! The original's signalling, through a Firestore document (shared/AV-ALOHA.md §10,
//! docs/research/webrtc-link.md §1.1): the robot writes its offer to the document
//! `<password>/<robotID>` of a Firestore project, the headset app reads it over Firestore's
//! REST API, answers by a `documents:commit` of the same document, and the robot, once it has
//! read the answer, deletes the document. Both sides here speak that REST API directly (the
//! robot as the original's admin client did, the app as its `WebRTCStreamer.cs` does), so a
//! person with the shipped app and a Firestore project can connect it to fovea.

use super::signal::http_request_url;
use crate::TeleopError;
use serde_json::{json, Value};

/// Where the document lives, and how fovea is allowed to write it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FirestoreConfig {
    /// The service's base URL (`https://firestore.googleapis.com`; another for a local stand-in).
    pub base_url: String,
    /// The Firestore project id (the app's `projectID`).
    pub project: String,
    /// The collection: the app's "password".
    pub collection: String,
    /// The document: the app's robot id.
    pub document: String,
    /// An OAuth access token for fovea's writes (`Authorization: Bearer …`), where the
    /// project's rules require one (the app itself reads and writes without).
    pub bearer: Option<String>,
}

impl FirestoreConfig {
    /// The default service, `PROJECT/PASSWORD/ROBOT_ID` as on the command line.
    pub fn parse(spec: &str) -> Result<Self, TeleopError> {
        let parts: Vec<&str> = spec.split('/').collect();
        match parts[..] {
            [project, collection, document] if parts.iter().all(|p| !p.is_empty()) => Ok(FirestoreConfig {
                base_url: "https://firestore.googleapis.com".into(),
                project: project.into(),
                collection: collection.into(),
                document: document.into(),
                bearer: None,
            }),
            _ => Err(TeleopError::Config(format!(
                "--firestore must be PROJECT/PASSWORD/ROBOT_ID (the app's project id, password and robot id), got {spec:?}"
            ))),
        }
    }

    /// The document's resource name.
    pub fn name(&self) -> String {
        format!(
            "projects/{}/databases/(default)/documents/{}/{}",
            self.project, self.collection, self.document
        )
    }

    fn url(&self, resource: &str) -> String {
        format!("{}/v1/{resource}", self.base_url.trim_end_matches('/'))
    }

    fn request(&self, method: &str, url: &str, body: Option<&str>) -> Result<(u16, String), TeleopError> {
        let auth = self.bearer.as_ref().map(|t| format!("Bearer {t}"));
        let headers: Vec<(&str, &str)> = auth.iter().map(|a| ("Authorization", a.as_str())).collect();
        http_request_url(method, url, body, &headers)
    }

    fn refused(what: &str, status: u16, body: &str) -> TeleopError {
        TeleopError::Network(format!("Firestore refused {what} ({status}): {}", body.trim()))
    }

    /// Writes the document `{sdp, type}` (creating or replacing it), as the robot does.
    pub fn write(&self, sdp: &str, kind: &str) -> Result<(), TeleopError> {
        let body =
            json!({"fields": {"sdp": {"stringValue": sdp}, "type": {"stringValue": kind}}}).to_string();
        let (status, reply) = self.request("PATCH", &self.url(&self.name()), Some(&body))?;
        if status != 200 {
            return Err(Self::refused("the offer", status, &reply));
        }
        Ok(())
    }

    /// The document's `(sdp, type)`, or None while there is none.
    pub fn read(&self) -> Result<Option<(String, String)>, TeleopError> {
        let (status, body) = self.request("GET", &self.url(&self.name()), None)?;
        if status == 404 {
            return Ok(None);
        }
        if status != 200 {
            return Err(Self::refused("a read", status, &body));
        }
        let v: Value = serde_json::from_str(&body)
            .map_err(|e| TeleopError::Network(format!("Firestore sent a document that is not JSON: {e}")))?;
        let field = |k: &str| v["fields"][k]["stringValue"].as_str().map(str::to_string);
        Ok(field("sdp").zip(field("type")))
    }

    /// Deletes the document (the robot, once it has the answer).
    pub fn delete(&self) -> Result<(), TeleopError> {
        let (status, body) = self.request("DELETE", &self.url(&self.name()), None)?;
        if status != 200 && status != 404 {
            return Err(Self::refused("the delete", status, &body));
        }
        Ok(())
    }

    /// Writes the answer as the headset app does (U:WebRTCStreamer.cs `Answer()`): a
    /// `documents:commit` whose body is built by string interpolation with only `\n` escaped,
    /// so the SDP's CRs travel raw inside the JSON string; no authentication.
    pub fn commit_answer_as_the_app(&self, sdp: &str) -> Result<(), TeleopError> {
        let sdp = sdp.replace('\n', "\\n");
        let body = format!(
            r#"{{"writes":[{{"update":{{"name":"{}","fields":{{"sdp":{{"stringValue":"{sdp}"}},"type":{{"stringValue":"answer"}}}}}}}}]}}"#,
            self.name()
        );
        let url = self.url(&format!("projects/{}/databases/(default)/documents:commit", self.project));
        let (status, reply) = http_request_url("POST", &url, Some(&body), &[])?;
        if status != 200 {
            return Err(Self::refused("the answer", status, &reply));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_document_is_named_as_the_app_reads_it() {
        let f = FirestoreConfig::parse("av-aloha-1234/secret/robot-1").unwrap();
        assert_eq!(f.name(), "projects/av-aloha-1234/databases/(default)/documents/secret/robot-1");
        assert_eq!(
            f.url(&f.name()),
            "https://firestore.googleapis.com/v1/projects/av-aloha-1234/databases/(default)/documents/secret/robot-1"
        );
        assert!(FirestoreConfig::parse("project/secret")
            .unwrap_err()
            .to_string()
            .contains("PROJECT/PASSWORD/ROBOT_ID"));
        assert!(FirestoreConfig::parse("p//r").is_err());
    }
}
