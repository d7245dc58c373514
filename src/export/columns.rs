//! A run's rows, gathered per entity between two flushes and sent as one chunk per entity
//! (issue 30). Logging row by row (`RecordingStream::log`) made one small Arrow array per
//! component per row and passed each row through the SDK's batcher: about 25 rows per slot,
//! most of an export's time. Here each entity's rows of a window are kept as plain values and
//! turned into Arrow columns once per flush.
//!
//! What a viewer sees is the same as row by row: each row keeps its three timelines (`sim_time`,
//! `slot`, `episode`) and the row id it would have had, taken when the row is logged, so rows at
//! the same time point (an episode's start clearing the paths its first points then fill) are
//! ordered as they were logged. The entities of a window are sent in the order they were first
//! logged in it, one chunk each, so the chunks of every export of a file are the same.

use std::collections::BTreeMap;

use rerun::log::{Chunk, ChunkComponents, ChunkId, RowId, TimeColumn};
use rerun::{
    Clear, Color, LineStrips2D, Points2D, RecordingStream, Scalars, SerializedComponentColumn,
    TextLog,
};

use super::{ExportError, rr};

/// A row's place on the three timelines: `sim_time` (ns), `slot`, `episode`.
pub type Times = [i64; 3];

/// One entity's rows of the window.
struct Rows {
    row_ids: Vec<RowId>,
    times: Vec<Times>,
    data: Data,
}

/// What an entity's rows hold (one archetype per entity).
enum Data {
    /// One position per row.
    Points(Vec<[f32; 2]>),
    /// `lengths[r]` strips in row r, each with its colour (and label, if any row has one);
    /// the strips' points one after another, strip k's `strip_lens[k]` of them.
    Strips {
        points: Vec<[f32; 2]>,
        strip_lens: Vec<usize>,
        colors: Vec<Color>,
        labels: Option<Vec<String>>,
        lengths: Vec<usize>,
    },
    /// `lengths[r]` values in row r.
    Scalars {
        values: Vec<f64>,
        lengths: Vec<usize>,
    },
    /// A recursive clear per row.
    Clear,
    /// A text and its level per row.
    Text {
        texts: Vec<String>,
        levels: Vec<String>,
    },
}

impl Data {
    fn kind(&self) -> &'static str {
        match self {
            Data::Points(_) => "points",
            Data::Strips { .. } => "strips",
            Data::Scalars { .. } => "scalars",
            Data::Clear => "clear",
            Data::Text { .. } => "text",
        }
    }
}

/// The window's rows, by entity, in the order the entities were first logged.
#[derive(Default)]
pub struct Columns {
    index: BTreeMap<String, usize>,
    entities: Vec<(String, Rows)>,
}

impl Columns {
    /// The entity's rows, a new row (its id taken now) at `t` appended; `empty` makes the data
    /// of a new entity.
    /// An entity holds one archetype: logging another to it is a bug of the caller (caught in
    /// debug builds; in release the chunk is refused at the flush, naming the entity).
    fn row(&mut self, entity: String, t: Times, empty: fn() -> Data) -> &mut Data {
        let i = match self.index.get(&entity) {
            Some(&i) => i,
            None => {
                let i = self.entities.len();
                self.index.insert(entity.clone(), i);
                let rows = Rows {
                    row_ids: Vec::new(),
                    times: Vec::new(),
                    data: empty(),
                };
                self.entities.push((entity, rows));
                i
            }
        };
        let rows = &mut self.entities[i].1;
        debug_assert_eq!(rows.data.kind(), empty().kind(), "one archetype per entity");
        rows.row_ids.push(RowId::new());
        rows.times.push(t);
        &mut rows.data
    }

    /// A row of one point.
    pub fn point(&mut self, entity: String, t: Times, p: (f32, f32)) {
        if let Data::Points(v) = self.row(entity, t, || Data::Points(Vec::new())) {
            v.push([p.0, p.1]);
        }
    }

    /// A row of line strips, each with its colour and, when `labels` is given, its label.
    pub fn strips<'a>(
        &mut self,
        entity: String,
        t: Times,
        strips: impl IntoIterator<Item = &'a [(f32, f32)]>,
        colors: &[Color],
        labels: Option<&[String]>,
    ) {
        let empty = || Data::Strips {
            points: Vec::new(),
            strip_lens: Vec::new(),
            colors: Vec::new(),
            labels: None,
            lengths: Vec::new(),
        };
        if let Data::Strips {
            points,
            strip_lens: s,
            colors: c,
            labels: l,
            lengths,
        } = self.row(entity, t, empty)
        {
            let before = s.len();
            for strip in strips {
                s.push(strip.len());
                points.extend(strip.iter().map(|&(x, y)| [x, y]));
            }
            lengths.push(s.len() - before);
            debug_assert_eq!(colors.len(), s.len() - before, "a colour per strip");
            debug_assert!(labels.is_none_or(|g| g.len() == s.len() - before));
            c.extend_from_slice(colors);
            if let Some(given) = labels {
                // The rows before the first labelled one had empty labels.
                let all = l.get_or_insert_with(|| vec![String::new(); before]);
                all.extend_from_slice(given);
            } else if let Some(all) = l {
                all.extend(std::iter::repeat_n(String::new(), s.len() - before));
            }
        }
    }

    /// A row of scalars.
    pub fn scalars(&mut self, entity: String, t: Times, values: &[f64]) {
        let empty = || Data::Scalars {
            values: Vec::new(),
            lengths: Vec::new(),
        };
        if let Data::Scalars { values: v, lengths } = self.row(entity, t, empty) {
            v.extend_from_slice(values);
            lengths.push(values.len());
        }
    }

    /// A recursive clear.
    pub fn clear(&mut self, entity: String, t: Times) {
        self.row(entity, t, || Data::Clear);
    }

    /// A text log row.
    pub fn text(&mut self, entity: String, t: Times, text: String, level: &str) {
        let empty = || Data::Text {
            texts: Vec::new(),
            levels: Vec::new(),
        };
        if let Data::Text { texts, levels } = self.row(entity, t, empty) {
            texts.push(text);
            levels.push(level.to_string());
        }
    }

    /// Sends every entity's rows as one chunk (in the order the entities were first logged)
    /// and empties the window.
    pub fn send(&mut self, rec: &RecordingStream) -> Result<(), ExportError> {
        self.index.clear();
        for (entity, rows) in std::mem::take(&mut self.entities) {
            let kind = rows.data.kind();
            let columns = columns(rows.data, rows.row_ids.len())?;
            let components: ChunkComponents = columns
                .into_iter()
                .map(|c| (c.descriptor, c.list_array))
                .collect();
            let times = &rows.times;
            let timelines = [
                TimeColumn::new_duration_nanos("sim_time", times.iter().map(|t| t[0])),
                TimeColumn::new_sequence("slot", times.iter().map(|t| t[1])),
                TimeColumn::new_sequence("episode", times.iter().map(|t| t[2])),
            ]
            .into_iter()
            .map(|c| (*c.timeline().name(), c))
            .collect();
            let chunk = Chunk::from_native_row_ids(
                ChunkId::new(),
                entity.as_str().into(),
                None,
                &rows.row_ids,
                timelines,
                components,
            )
            .map_err(|e| ExportError::Rerun(format!("{entity} ({kind}): {e}")))?;
            rec.send_chunk(chunk);
        }
        Ok(())
    }
}

/// The Arrow columns of `rows` rows of `data`.
fn columns(data: Data, rows: usize) -> Result<Vec<SerializedComponentColumn>, ExportError> {
    let ones = || std::iter::repeat_n(1usize, rows);
    Ok(match data {
        Data::Points(p) => {
            rr(Points2D::update_fields().with_positions(p).columns(ones()))?.collect()
        }
        Data::Strips {
            points,
            strip_lens,
            colors,
            labels,
            lengths,
        } => {
            let mut rest = &points[..];
            let strips = strip_lens.iter().map(|&n| {
                let (strip, tail) = rest.split_at(n);
                rest = tail;
                strip.iter().copied()
            });
            let mut a = LineStrips2D::update_fields()
                .with_strips(strips)
                .with_colors(colors);
            if let Some(l) = labels {
                a = a.with_labels(l);
            }
            rr(a.columns(lengths))?.collect()
        }
        Data::Scalars { values, lengths } => rr(Scalars::update_fields()
            .with_scalars(values)
            .columns(lengths))?
        .collect(),
        Data::Clear => rr(Clear::update_fields()
            .with_many_is_recursive(vec![true; rows])
            .columns(ones()))?
        .collect(),
        Data::Text { texts, levels } => rr(TextLog::update_fields()
            .with_many_text(texts)
            .with_many_level(levels)
            .columns(ones()))?
        .collect(),
    })
}
