//! Parquet tables of a dataset: writing and reading record batches, the episode and task
//! tables, and the columns fovea reads back.

use crate::format::{file_err, DatasetError, EpisodeRecord, VideoRef};
use crate::stats::FeatureStats;
use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{Array, ArrayRef, Float64Array, Int64Array, ListArray, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Fields, Schema};
use fovea_sim::image::write_atomic;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::json;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;

pub(crate) fn image_struct_fields() -> Fields {
    Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)])
}

pub(crate) const STAT_NAMES: [&str; 5] = ["min", "max", "mean", "std", "count"];

pub(crate) fn episodes_batch(episodes: &[EpisodeRecord]) -> Result<RecordBatch, DatasetError> {
    let int = |f: &dyn Fn(&EpisodeRecord) -> u64| -> ArrayRef {
        Arc::new(Int64Array::from(episodes.iter().map(|e| f(e) as i64).collect::<Vec<_>>()))
    };
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for e in episodes {
        for t in &e.tasks {
            tasks.values().append_value(t);
        }
        tasks.append(true);
    }
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new("tasks", DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))), true),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
        Field::new("meta/episodes/chunk_index", DataType::Int64, true),
        Field::new("meta/episodes/file_index", DataType::Int64, true),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        int(&|e| e.episode_index),
        Arc::new(tasks.finish()),
        int(&|e| e.length),
        int(&|e| e.data_file.0),
        int(&|e| e.data_file.1),
        int(&|e| e.dataset_range.0),
        int(&|e| e.dataset_range.1),
        int(&|_| 0),
        int(&|_| 0),
    ];
    if episodes.iter().any(|e| e.seed.is_some()) {
        fields.push(Field::new("seed", DataType::Int64, true));
        let seeds: Vec<Option<i64>> = episodes.iter().map(|e| e.seed.map(|v| v as i64)).collect();
        columns.push(Arc::new(Int64Array::from(seeds)));
    }
    let video_keys: Vec<String> =
        episodes.first().map(|e| e.videos.keys().cloned().collect()).unwrap_or_default();
    for key in &video_keys {
        let refs: Vec<Option<&VideoRef>> = episodes.iter().map(|e| e.videos.get(key)).collect();
        for (name, pick) in [("chunk_index", 0usize), ("file_index", 1)] {
            fields.push(Field::new(format!("videos/{key}/{name}"), DataType::Int64, true));
            let v: Vec<i64> = refs
                .iter()
                .map(|r| r.map_or(0, |r| if pick == 0 { r.file.0 } else { r.file.1 }) as i64)
                .collect();
            columns.push(Arc::new(Int64Array::from(v)));
        }
        for (name, pick) in [("from_timestamp", 0usize), ("to_timestamp", 1)] {
            fields.push(Field::new(format!("videos/{key}/{name}"), DataType::Float64, true));
            let v: Vec<f64> = refs
                .iter()
                .map(|r| r.map_or(0.0, |r| if pick == 0 { r.span_s.0 } else { r.span_s.1 }))
                .collect();
            columns.push(Arc::new(Float64Array::from(v)));
        }
    }
    let keys: Vec<String> = episodes.first().map(|e| e.stats.keys().cloned().collect()).unwrap_or_default();
    for key in keys {
        for stat in STAT_NAMES {
            let mut b = ListBuilder::new(arrow_array::builder::Float64Builder::new());
            for e in episodes {
                let s = e.stats.get(&key);
                let values: Vec<f64> = match (s, stat) {
                    (Some(s), "min") => s.min.clone(),
                    (Some(s), "max") => s.max.clone(),
                    (Some(s), "mean") => s.mean.clone(),
                    (Some(s), "std") => s.std.clone(),
                    (Some(s), _) => vec![s.count as f64],
                    (None, _) => vec![],
                };
                b.values().append_slice(&values);
                b.append(true);
            }
            let col: ListArray = b.finish();
            fields.push(Field::new(
                format!("stats/{key}/{stat}"),
                DataType::List(Arc::new(Field::new("item", DataType::Float64, true))),
                true,
            ));
            columns.push(Arc::new(col));
        }
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
        .map_err(|e| DatasetError::BadFrame(e.to_string()))
}

pub(crate) fn tasks_batch(tasks: &[String]) -> Result<RecordBatch, DatasetError> {
    // pandas reads "task" back as the index because of this metadata (NOTES.md): without it
    // LeRobot returns the wrong task strings.
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "fovea", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let mut metadata = HashMap::new();
    metadata.insert("pandas".to_string(), pandas.to_string());
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("task", DataType::Utf8, true),
    ])
    .with_metadata(metadata);
    RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from((0..tasks.len() as i64).collect::<Vec<_>>())),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|e| DatasetError::BadFrame(e.to_string()))
}

/// Writes one record batch as a parquet file, atomically.
pub(crate) fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), DatasetError> {
    write_parquet_batches(path, std::slice::from_ref(batch))
}

/// Writes record batches as they come (one row group each, so that only one is in memory) into
/// one parquet file, through a temporary file that a failure removes at once.
pub(crate) fn write_parquet_streamed(
    path: &Path,
    schema: Arc<Schema>,
    batches: impl Iterator<Item = Result<RecordBatch, DatasetError>>,
) -> Result<(), DatasetError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let io = |action, p: &Path, e| file_err(p, fovea_sim::SimError::io(action, p, e));
    std::fs::create_dir_all(dir).map_err(|e| io("creating", dir, e))?;
    let name = path.file_name().unwrap_or_default().to_string_lossy().to_string();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let written = (|| {
        let file = std::fs::File::create(&tmp).map_err(|e| io("writing", path, e))?;
        let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
        let mut writer = ArrowWriter::try_new(std::io::BufWriter::new(file), schema, Some(props))
            .map_err(|e| file_err(path, e))?;
        for batch in batches {
            writer.write(&batch?).map_err(|e| parquet_err(path, e))?;
            writer.flush().map_err(|e| parquet_err(path, e))?;
        }
        let file = writer.into_inner().map_err(|e| parquet_err(path, e))?;
        let file = file.into_inner().map_err(|e| io("writing", path, e.into_error()))?;
        file.sync_data().map_err(|e| io("writing", path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| io("renaming into", path, e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// A parquet error, with the free space when it is an I/O error of a full disk.
pub(crate) fn parquet_err(path: &Path, e: parquet::errors::ParquetError) -> DatasetError {
    match e {
        parquet::errors::ParquetError::External(inner) => match inner.downcast::<std::io::Error>() {
            Ok(io) => file_err(path, fovea_sim::SimError::io("writing", path, *io)),
            Err(other) => file_err(path, other),
        },
        other => file_err(path, other),
    }
}

/// Writes record batches of one schema as one parquet file, atomically.
pub(crate) fn write_parquet_batches(path: &Path, batches: &[RecordBatch]) -> Result<(), DatasetError> {
    let first = batches.first().ok_or_else(|| file_err(path, "nothing to write"))?;
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut buf = Vec::new();
    let mut writer =
        ArrowWriter::try_new(&mut buf, first.schema(), Some(props)).map_err(|e| file_err(path, e))?;
    for batch in batches {
        writer.write(batch).map_err(|e| file_err(path, e))?;
    }
    writer.close().map_err(|e| file_err(path, e))?;
    write_atomic(path, &buf).map_err(|e| file_err(path, e))
}

/// Reads every record batch of a parquet file.
pub(crate) fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, DatasetError> {
    read_parquet_columns(path, None)
}

/// Reads only the top-level columns `names` (all of them for `None`): checks that need one
/// small column do not decode the images.
pub(crate) fn read_parquet_columns(
    path: &Path,
    names: Option<&[&str]>,
) -> Result<Vec<RecordBatch>, DatasetError> {
    read_parquet_selected(path, names, None)
}

/// Rows `from..from + count` of the top-level columns `names`, decoding only the pages that
/// hold them.
pub(crate) fn read_parquet_rows(
    path: &Path,
    names: &[&str],
    from: usize,
    count: usize,
) -> Result<Vec<RecordBatch>, DatasetError> {
    read_parquet_selected(path, Some(names), Some((from, count)))
}

/// The top-level columns `names` (all for `None`) of the rows `(from, count)` (all for `None`).
pub(crate) fn read_parquet_selected(
    path: &Path,
    names: Option<&[&str]>,
    rows: Option<(usize, usize)>,
) -> Result<Vec<RecordBatch>, DatasetError> {
    use parquet::arrow::arrow_reader::{RowSelection, RowSelector};
    let file = std::fs::File::open(path).map_err(|e| file_err(path, e))?;
    let mut builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| file_err(path, format!("not a readable parquet file ({e})")))?;
    if let Some(names) = names {
        // Column names hold dots ("observation.state"), so select root fields by index.
        let roots: Vec<usize> = builder
            .schema()
            .fields()
            .iter()
            .enumerate()
            .filter(|(_, f)| names.contains(&f.name().as_str()))
            .map(|(i, _)| i)
            .collect();
        let mask = parquet::arrow::ProjectionMask::roots(builder.parquet_schema(), roots);
        builder = builder.with_projection(mask);
    }
    if let Some((from, count)) = rows {
        builder = builder.with_row_selection(RowSelection::from(vec![
            RowSelector::skip(from),
            RowSelector::select(count),
        ]));
    }
    let reader = builder.build().map_err(|e| file_err(path, e))?;
    reader.map(|b| b.map_err(|e| file_err(path, e))).collect()
}

/// The top-level column names of a parquet file (its metadata only).
pub(crate) fn parquet_column_names(path: &Path) -> Result<Vec<String>, DatasetError> {
    let file = std::fs::File::open(path).map_err(|e| file_err(path, e))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| file_err(path, format!("not a readable parquet file ({e})")))?;
    Ok(builder.schema().fields().iter().map(|f| f.name().to_string()).collect())
}

/// Column `name` of `batch` as a concrete array type.
pub(crate) fn column<'a, T: 'static>(
    batch: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a T, DatasetError> {
    batch
        .column_by_name(name)
        .ok_or_else(|| file_err(path, format!("no column '{name}'")))?
        .as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| file_err(path, format!("column '{name}' has an unexpected type")))
}

/// The video references stored in an episode table row (`videos/<key>/...` columns).
pub(crate) fn episode_videos(batch: &RecordBatch, row: usize) -> BTreeMap<String, VideoRef> {
    let mut out = BTreeMap::new();
    let schema = batch.schema();
    for field in schema.fields() {
        let Some(key) = field.name().strip_prefix("videos/").and_then(|r| r.strip_suffix("/chunk_index"))
        else {
            continue;
        };
        let int = |n: &str| {
            batch
                .column_by_name(&format!("videos/{key}/{n}"))
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>().map(|a| a.value(row) as u64))
        };
        let float = |n: &str| {
            batch
                .column_by_name(&format!("videos/{key}/{n}"))
                .and_then(|c| c.as_any().downcast_ref::<Float64Array>().map(|a| a.value(row)))
        };
        if let (Some(c), Some(f), Some(a), Some(b)) =
            (int("chunk_index"), int("file_index"), float("from_timestamp"), float("to_timestamp"))
        {
            out.insert(key.to_string(), VideoRef { file: (c, f), span_s: (a, b) });
        }
    }
    out
}

/// The per-episode stats stored in an episode table row.
pub(crate) fn episode_stats(batch: &RecordBatch, row: usize) -> BTreeMap<String, FeatureStats> {
    let mut out: BTreeMap<String, FeatureStats> = BTreeMap::new();
    let schema = batch.schema();
    for (i, field) in schema.fields().iter().enumerate() {
        let Some(rest) = field.name().strip_prefix("stats/") else { continue };
        let Some((key, stat)) = rest.rsplit_once('/') else { continue };
        let Some(list) = batch.column(i).as_any().downcast_ref::<ListArray>() else { continue };
        let values = list.value(row);
        let Some(values) = values.as_any().downcast_ref::<Float64Array>() else { continue };
        let v: Vec<f64> = values.values().to_vec();
        let e = out.entry(key.to_string()).or_insert(FeatureStats {
            min: vec![],
            max: vec![],
            mean: vec![],
            std: vec![],
            count: 0,
        });
        match stat {
            "min" => e.min = v,
            "max" => e.max = v,
            "mean" => e.mean = v,
            "std" => e.std = v,
            "count" => e.count = v.first().copied().unwrap_or(0.0) as u64,
            _ => {}
        }
    }
    out
}
