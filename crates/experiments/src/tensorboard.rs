//! TensorBoard event files: the records `tensorboard --logdir` reads, written beside
//! `metrics.csv` with the same metrics at the same steps.
//!
//! A file is a sequence of TFRecords: `u64` length, masked CRC-32C of the length, the
//! serialised `Event` proto, masked CRC-32C of the data (all little-endian). The first event
//! holds `file_version = "brain.Event:2"`; then each metrics event is one `Event` whose
//! `Summary` holds the values as `simple_value`s, and the resolved config is a text summary
//! (the text plugin's string tensor). The protos are the subset of TensorBoard's
//! `event.proto`, `summary.proto`, `tensor.proto` and `tensor_shape.proto` that this needs,
//! with their field numbers.

use prost::Message;
use std::path::{Path, PathBuf};

#[derive(Clone, PartialEq, Message)]
pub struct Event {
    #[prost(double, tag = "1")]
    pub wall_time: f64,
    #[prost(int64, tag = "2")]
    pub step: i64,
    #[prost(string, optional, tag = "3")]
    pub file_version: Option<String>,
    #[prost(message, optional, tag = "5")]
    pub summary: Option<Summary>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Summary {
    #[prost(message, repeated, tag = "1")]
    pub value: Vec<Value>,
}

#[derive(Clone, PartialEq, Message)]
pub struct Value {
    #[prost(string, tag = "1")]
    pub tag: String,
    #[prost(float, optional, tag = "2")]
    pub simple_value: Option<f32>,
    #[prost(message, optional, tag = "8")]
    pub tensor: Option<TensorProto>,
    #[prost(message, optional, tag = "9")]
    pub metadata: Option<SummaryMetadata>,
}

#[derive(Clone, PartialEq, Message)]
pub struct SummaryMetadata {
    #[prost(message, optional, tag = "1")]
    pub plugin_data: Option<PluginData>,
}

#[derive(Clone, PartialEq, Message)]
pub struct PluginData {
    #[prost(string, tag = "1")]
    pub plugin_name: String,
    #[prost(bytes = "vec", tag = "2")]
    pub content: Vec<u8>,
}

#[derive(Clone, PartialEq, Message)]
pub struct TensorProto {
    /// `DataType`; 7 is `DT_STRING`.
    #[prost(int32, tag = "1")]
    pub dtype: i32,
    #[prost(message, optional, tag = "2")]
    pub tensor_shape: Option<TensorShapeProto>,
    #[prost(bytes = "vec", repeated, tag = "8")]
    pub string_val: Vec<Vec<u8>>,
}

/// A scalar shape: no dimensions.
#[derive(Clone, PartialEq, Message)]
pub struct TensorShapeProto {}

const DT_STRING: i32 = 7;

/// TFRecord's masked CRC-32C.
fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c::crc32c(bytes);
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// `event` framed as one TFRecord, appended to `out`.
pub fn frame(event: &Event, out: &mut Vec<u8>) {
    let data = event.encode_to_vec();
    let len = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(&data);
    out.extend_from_slice(&masked_crc(&data).to_le_bytes());
}

/// The whole, intact records of `bytes`, each as its byte range and decoded event. Reading
/// stops at the first short or corrupt record (a file cut by a kill mid-write).
pub fn records(bytes: &[u8]) -> Vec<(std::ops::Range<usize>, Event)> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(header) = bytes.get(at..at + 12) {
        let len = u64::from_le_bytes(header[..8].try_into().unwrap_or_default()) as usize;
        let len_crc = u32::from_le_bytes(header[8..].try_into().unwrap_or_default());
        if masked_crc(&header[..8]) != len_crc {
            break;
        }
        let Some(end) = (at + 12).checked_add(len).and_then(|e| e.checked_add(4)) else {
            break;
        };
        let Some(record) = bytes.get(at..end) else {
            break;
        };
        let data = &record[12..12 + len];
        let crc = u32::from_le_bytes(record[12 + len..].try_into().unwrap_or_default());
        if masked_crc(data) != crc {
            break;
        }
        let Ok(event) = Event::decode(data) else {
            break;
        };
        out.push((at..end, event));
        at = end;
    }
    out
}

fn now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The first event of every file.
pub fn file_version() -> Event {
    Event {
        wall_time: now(),
        step: 0,
        file_version: Some("brain.Event:2".into()),
        summary: None,
    }
}

/// One event of scalars at `step`, under the metrics' own names.
pub fn scalars(step: u64, values: &[(String, f64)]) -> Event {
    Event {
        wall_time: now(),
        step: step as i64,
        file_version: None,
        summary: Some(Summary {
            value: values
                .iter()
                .map(|(tag, v)| Value {
                    tag: tag.clone(),
                    simple_value: Some(*v as f32),
                    tensor: None,
                    metadata: None,
                })
                .collect(),
        }),
    }
}

/// A text summary (TensorBoard's Text tab): a scalar string tensor for the `text` plugin.
pub fn text(step: u64, tag: &str, text: &str) -> Event {
    Event {
        wall_time: now(),
        step: step as i64,
        file_version: None,
        summary: Some(Summary {
            value: vec![Value {
                tag: tag.into(),
                simple_value: None,
                tensor: Some(TensorProto {
                    dtype: DT_STRING,
                    tensor_shape: Some(TensorShapeProto {}),
                    string_val: vec![text.as_bytes().to_vec()],
                }),
                metadata: Some(SummaryMetadata {
                    plugin_data: Some(PluginData {
                        plugin_name: "text".into(),
                        content: Vec::new(),
                    }),
                }),
            }],
        }),
    }
}

pub fn is_text(event: &Event) -> bool {
    event
        .summary
        .as_ref()
        .is_some_and(|s| s.value.iter().any(|v| v.tensor.is_some()))
}

/// The run's event file in `dir` if it has one (`events.out.tfevents.*.sa`).
pub fn existing(dir: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("events.out.tfevents.") && n.ends_with(".sa"))
        })
        .collect();
    found.sort();
    found.into_iter().next()
}

/// A new event file name, as TensorBoard's writers name them.
pub fn new_path(dir: &Path) -> PathBuf {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .ok()
        .filter(|h| !h.is_empty() && !h.contains('/'))
        .unwrap_or_else(|| "localhost".into());
    dir.join(format!("events.out.tfevents.{}.{host}.sa", now() as u64))
}

/// The bytes of `file` keeping what a run resumed at `global_step` keeps: whole records up to
/// that step, without the config texts written at or after it (the resumed run writes its
/// own), so that every step shows once.
pub fn truncated(bytes: &[u8], global_step: u64) -> Vec<u8> {
    let mut out = Vec::new();
    for (range, event) in records(bytes) {
        let step = event.step.max(0) as u64;
        let keep = event.file_version.is_some()
            || if is_text(&event) {
                step < global_step
            } else {
                step <= global_step
            };
        if keep {
            out.extend_from_slice(&bytes[range]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_masked_crc_and_framing_match_tensorflow() {
        // TensorFlow's crc32c_test: the CRC-32C of "123456789" is 0xe3069283.
        assert_eq!(crc32c::crc32c(b"123456789"), 0xe306_9283);
        // An Event {wall_time: 1.5, step: 3, summary {value {tag: "a/b" simple_value: 2.5}}}
        // as TensorBoard's own protos serialise it (event_pb2, printed in hex).
        let e = Event {
            wall_time: 1.5,
            step: 3,
            file_version: None,
            summary: Some(Summary {
                value: vec![Value {
                    tag: "a/b".into(),
                    simple_value: Some(2.5),
                    tensor: None,
                    metadata: None,
                }],
            }),
        };
        let hex: String = e
            .encode_to_vec()
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(hex, "09000000000000f83f10032a0c0a0a0a03612f621500002040");
        let mut framed = Vec::new();
        frame(&e, &mut framed);
        frame(&text(5, "config", "x = 1"), &mut framed);
        let back = records(&framed);
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].1, e);
        // Cut inside the second record: only the first is whole.
        assert_eq!(records(&framed[..framed.len() - 3]).len(), 1);
        let mut flipped = framed.clone();
        let last = flipped.len() - 6;
        flipped[last] ^= 1;
        assert_eq!(records(&flipped).len(), 1);
    }

    #[test]
    fn truncation_keeps_steps_up_to_the_checkpoint_and_drops_later_config_texts() {
        let mut bytes = Vec::new();
        frame(&file_version(), &mut bytes);
        frame(&text(0, "config", "a"), &mut bytes);
        for step in [10, 20, 30] {
            frame(&scalars(step, &[("x".into(), step as f64)]), &mut bytes);
        }
        frame(&text(20, "config", "b"), &mut bytes);
        let kept = records(&truncated(&bytes, 20));
        let steps: Vec<i64> = kept.iter().map(|(_, e)| e.step).collect();
        assert_eq!(steps, vec![0, 0, 10, 20]);
        assert!(
            kept[1].1.summary.as_ref().unwrap().value[0]
                .tensor
                .is_some()
        );
    }
}
