//! VP8 frames into RTP payloads (RFC 7741) with the original link's frame-id trailer, and back.
//!
//! Every payload starts with the 4-byte VP8 payload descriptor fovea writes: X = 1 (extension
//! present), S = 1 on the frame's first packet, partition id 0, then I = 1 and a 15-bit picture
//! id (M = 1) that counts frames. Payloads are at most [`MAX_PAYLOAD_BYTES`]; the frame's id
//! then goes **after** the last payload, as 4 bytes big-endian (shared/AV-ALOHA.md §10: the
//! robot appends it to the frame's last RTP payload). A receiver that reassembles the frame
//! sees `VP8 bitstream ‖ id`, which is what the headset app's encoded-frame transform strips;
//! [`split_frame_id`] does the same.

/// Largest RTP payload before the trailer: descriptor and VP8 data (leaves room under a
/// 1 500-byte MTU for the IP, UDP, RTP, SRTP and extension headers).
pub const MAX_PAYLOAD_BYTES: usize = 1200;
/// Bytes of the payload descriptor fovea writes.
pub const DESCRIPTOR_BYTES: usize = 4;
/// Bytes of the frame-id trailer.
pub const TRAILER_BYTES: usize = 4;

/// Cuts frames into payloads, counting pictures.
#[derive(Clone, Debug)]
pub struct Vp8Packetizer {
    picture_id: u16,
}

impl Vp8Packetizer {
    /// A packetizer whose first picture id is `first_picture_id` (15 bits; a random start, as
    /// RFC 7741 advises).
    pub fn new(first_picture_id: u16) -> Self {
        Vp8Packetizer { picture_id: first_picture_id & 0x7fff }
    }

    /// The RTP payloads of one frame, in order (the last one gets the RTP marker bit), with
    /// `frame_id` appended to the last. An empty frame gives no payloads.
    pub fn packetize(&mut self, frame: &[u8], frame_id: u32) -> Vec<Vec<u8>> {
        if frame.is_empty() {
            return vec![];
        }
        let pid = self.picture_id;
        self.picture_id = (self.picture_id + 1) & 0x7fff;
        let chunk = MAX_PAYLOAD_BYTES - DESCRIPTOR_BYTES;
        let count = frame.len().div_ceil(chunk);
        let mut payloads: Vec<Vec<u8>> = frame
            .chunks(chunk)
            .enumerate()
            .map(|(i, data)| {
                let start = if i == 0 { 0x10 } else { 0x00 };
                let mut p = Vec::with_capacity(DESCRIPTOR_BYTES + data.len() + TRAILER_BYTES);
                p.extend_from_slice(&[0x80 | start, 0x80, 0x80 | (pid >> 8) as u8, pid as u8]);
                p.extend_from_slice(data);
                p
            })
            .collect();
        debug_assert_eq!(payloads.len(), count);
        payloads
            .last_mut()
            .expect("a non-empty frame has a payload")
            .extend_from_slice(&frame_id.to_be_bytes());
        payloads
    }
}

/// Why payloads do not make a frame.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum Vp8PayloadError {
    /// A payload is shorter than its descriptor says.
    #[error("a VP8 payload is cut short")]
    Short,
    /// The first payload does not start a frame (S = 1, partition 0).
    #[error("the first payload does not start a frame")]
    NoStart,
    /// Payloads of several pictures.
    #[error("payloads of different pictures")]
    MixedPictures,
}

/// One payload's descriptor length and fields: (bytes, starts a partition, picture id).
fn descriptor(payload: &[u8]) -> Result<(usize, bool, Option<u16>), Vp8PayloadError> {
    let first = *payload.first().ok_or(Vp8PayloadError::Short)?;
    let start = first & 0x10 != 0 && first & 0x07 == 0;
    let mut len = 1;
    let mut picture = None;
    if first & 0x80 != 0 {
        let ext = *payload.get(1).ok_or(Vp8PayloadError::Short)?;
        len = 2;
        if ext & 0x80 != 0 {
            let b = *payload.get(len).ok_or(Vp8PayloadError::Short)?;
            if b & 0x80 != 0 {
                let lo = *payload.get(len + 1).ok_or(Vp8PayloadError::Short)?;
                picture = Some((((b & 0x7f) as u16) << 8) | lo as u16);
                len += 2;
            } else {
                picture = Some(b as u16);
                len += 1;
            }
        }
        // TL0PICIDX (L), then TID/KEYIDX (T or K).
        if ext & 0x40 != 0 {
            len += 1;
        }
        if ext & 0x30 != 0 {
            len += 1;
        }
    }
    if payload.len() < len {
        return Err(Vp8PayloadError::Short);
    }
    Ok((len, start, picture))
}

/// The assembled frame of one picture's payloads, in order (what an RTP receiver hands its
/// encoded-frame transform: with the trailer at the end), and its picture id.
pub fn depacketize(payloads: &[&[u8]]) -> Result<(Vec<u8>, Option<u16>), Vp8PayloadError> {
    let mut frame = Vec::new();
    let mut picture = None;
    for (i, payload) in payloads.iter().enumerate() {
        let (len, start, pid) = descriptor(payload)?;
        if i == 0 {
            if !start {
                return Err(Vp8PayloadError::NoStart);
            }
            picture = pid;
        } else if pid != picture {
            return Err(Vp8PayloadError::MixedPictures);
        }
        frame.extend_from_slice(&payload[len..]);
    }
    Ok((frame, picture))
}

/// An assembled frame's VP8 bitstream and the frame id its last 4 bytes carry (`None` for a
/// frame shorter than the trailer).
pub fn split_frame_id(frame: &[u8]) -> Option<(&[u8], u32)> {
    let at = frame.len().checked_sub(TRAILER_BYTES)?;
    let id = u32::from_be_bytes(frame[at..].try_into().expect("4 bytes"));
    Some((&frame[..at], id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_small_frame_is_one_payload_with_the_descriptor_and_the_trailer_by_hand() {
        let mut p = Vp8Packetizer::new(0x1234);
        let payloads = p.packetize(&[0xaa, 0xbb], 0x01020304);
        assert_eq!(payloads, vec![vec![0x90, 0x80, 0x92, 0x34, 0xaa, 0xbb, 1, 2, 3, 4]]);
        // The next frame has the next picture id; ids wrap at 15 bits.
        assert_eq!(&p.packetize(&[0xcc], 7)[0][..4], &[0x90, 0x80, 0x92, 0x35]);
        let mut wrap = Vp8Packetizer::new(0x7fff);
        wrap.packetize(&[1], 0);
        assert_eq!(&wrap.packetize(&[1], 0)[0][2..4], &[0x80, 0x00]);
        assert!(p.packetize(&[], 9).is_empty());
    }

    #[test]
    fn a_large_frame_splits_and_reassembles_with_its_id_at_the_end() {
        let frame: Vec<u8> = (0..3000u32).map(|i| (i * 7 % 251) as u8).collect();
        let payloads = Vp8Packetizer::new(5).packetize(&frame, 424242);
        assert_eq!(payloads.len(), 3, "1196 data bytes a payload");
        assert!(payloads[..2].iter().all(|p| p.len() == MAX_PAYLOAD_BYTES));
        assert_eq!(payloads[2].len(), DESCRIPTOR_BYTES + 3000 - 2 * 1196 + TRAILER_BYTES);
        assert_eq!(payloads[1][0], 0x80, "only the first payload starts the frame");
        let refs: Vec<&[u8]> = payloads.iter().map(Vec::as_slice).collect();
        let (assembled, picture) = depacketize(&refs).unwrap();
        assert_eq!(picture, Some(5));
        let (vp8, id) = split_frame_id(&assembled).unwrap();
        assert_eq!((vp8, id), (frame.as_slice(), 424242));
        // Out of order, or a picture's middle alone, is refused.
        assert_eq!(depacketize(&[refs[1], refs[0]]), Err(Vp8PayloadError::NoStart));
        assert_eq!(depacketize(&[&refs[0][..3]]), Err(Vp8PayloadError::Short));
        assert_eq!(split_frame_id(&[1, 2]), None);
    }

    #[test]
    fn descriptors_other_implementations_write_are_read() {
        // No extension (X = 0): one byte; a 7-bit picture id; TL0PICIDX and TID present.
        assert_eq!(descriptor(&[0x10, 9]).unwrap(), (1, true, None));
        assert_eq!(descriptor(&[0x90, 0x80, 0x05, 9]).unwrap(), (3, true, Some(5)));
        assert_eq!(descriptor(&[0x80, 0xe0, 0x81, 0x02, 7, 0x40, 9]).unwrap(), (6, false, Some(0x102)));
    }
}
