//! The seven gesture styles and their one-hot order (SPEC §2.10; fixed by the released
//! checkpoint).

use serde::{Deserialize, Serialize};

/// A gesture style.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Style {
    /// One-hot index 0.
    Happy,
    /// 1.
    Sad,
    /// 2 (every Trinity take).
    Neutral,
    /// 3.
    Old,
    /// 4.
    Angry,
    /// 5.
    Relaxed,
    /// 6.
    Still,
}

impl Style {
    /// All styles in one-hot order.
    pub const ALL: [Style; 7] =
        [Style::Happy, Style::Sad, Style::Neutral, Style::Old, Style::Angry, Style::Relaxed, Style::Still];

    /// The one-hot index.
    pub fn index(self) -> usize {
        Style::ALL.iter().position(|s| *s == self).unwrap_or(2)
    }

    /// The style of a label such as "Happy" (case ignored), if it is one of the seven.
    pub fn from_label(label: &str) -> Option<Style> {
        Style::ALL.into_iter().find(|s| s.name().eq_ignore_ascii_case(label))
    }

    /// The name as take names write it.
    pub fn name(self) -> &'static str {
        match self {
            Style::Happy => "Happy",
            Style::Sad => "Sad",
            Style::Neutral => "Neutral",
            Style::Old => "Old",
            Style::Angry => "Angry",
            Style::Relaxed => "Relaxed",
            Style::Still => "Still",
        }
    }

    /// The 7-d one-hot vector.
    pub fn one_hot(self) -> [f32; 7] {
        let mut v = [0.0; 7];
        v[self.index()] = 1.0;
        v
    }
}

impl std::fmt::Display for Style {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hot_order_is_the_checkpoints() {
        let names: Vec<&str> = Style::ALL.iter().map(|s| s.name()).collect();
        assert_eq!(names, ["Happy", "Sad", "Neutral", "Old", "Angry", "Relaxed", "Still"]);
        assert_eq!(Style::from_label("neutral"), Some(Style::Neutral));
        assert_eq!(Style::Neutral.one_hot()[2], 1.0);
        assert_eq!(Style::from_label("Speech"), None);
    }
}
