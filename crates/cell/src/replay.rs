//! Recorded marks replayed through a [`Controller`]: one frame a line, `stamp_s u1 v1 u2 v2 u3 v3 u4 v4`
//! (pixels; `- -` for a mark not seen), blank lines skipped.

use crate::controller::{Controller, Frame, Output};
use crate::observe::Observation;
use geometry::Point2;

/// Why a line of a recording was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// A line without its 9 fields.
    #[error("a line needs 9 fields: {line}")]
    Fields {
        /// The line.
        line: String,
    },
    /// A field that is not a number.
    #[error("{field:?} is not a number in the line: {line}")]
    Number {
        /// The field.
        field: String,
        /// The line.
        line: String,
    },
}

/// One recorded frame of the 4 marks, without joint readings.
pub fn parse_frame(line: &str) -> Result<Frame<'static>, ReplayError> {
    let f: Vec<&str> = line.split_whitespace().collect();
    if f.len() != 9 {
        return Err(ReplayError::Fields { line: line.into() });
    }
    let number = |field: &str| {
        field.parse::<f64>().map_err(|_| ReplayError::Number { field: field.into(), line: line.into() })
    };
    let mut seen = [None; 4];
    for (j, m) in seen.iter_mut().enumerate() {
        if f[1 + 2 * j] != "-" {
            *m = Some(Point2::new(number(f[1 + 2 * j])?, number(f[2 + 2 * j])?));
        }
    }
    Ok(Frame { stamp_s: number(f[0])?, observation: Observation::Marks(seen), joints: None })
}

/// The controller's output for each frame of `recording`, in order.
pub fn replay(controller: &mut Controller, recording: &str) -> Result<Vec<Output>, ReplayError> {
    let mut outputs = Vec::new();
    for line in recording.lines().filter(|l| !l.trim().is_empty()) {
        outputs.push(controller.on_frame(&parse_frame(line)?));
    }
    Ok(outputs)
}

/// One output as a line: time stamp (s), status, image error (px, `decimals` digits), linear velocity (m/s, in G).
pub fn describe(out: &Output, decimals: usize) -> String {
    let v = out.twist.linear;
    format!(
        "{:.2} s  {:<8} error {:>7.decimals$} px  v = ({:+.4}, {:+.4}, {:+.4}) m/s",
        out.stamp_s,
        out.status.name(),
        out.error_px,
        v.x,
        v.y,
        v.z
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_parses_with_a_hidden_mark_and_bad_lines_are_refused() {
        let f = parse_frame("0.04 1 2 - - 5 6 7.5 8").unwrap();
        assert_eq!(f.stamp_s, 0.04);
        let Observation::Marks(m) = f.observation else { panic!("not marks") };
        assert_eq!(
            m,
            [Some(Point2::new(1.0, 2.0)), None, Some(Point2::new(5.0, 6.0)), Some(Point2::new(7.5, 8.0))]
        );
        assert!(matches!(parse_frame("0.0 1 2"), Err(ReplayError::Fields { .. })));
        assert!(matches!(parse_frame("0.0 1 x 3 4 5 6 7 8"), Err(ReplayError::Number { .. })));
    }
}
