//! Whitespace-separated tokens with line numbers. Braces are tokens of their own even when
//! glued to a word (`Hips{`). Splits only at ASCII bytes, so any UTF-8 text is safe to slice.

/// A token and the 1-based line it starts on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Token<'a> {
    pub text: &'a str,
    pub line: usize,
}

pub(crate) struct Lexer<'a> {
    src: &'a str,
    pos: usize,
    line: usize,
    /// Line of the last token returned (where "found end of file" errors point).
    last_token_line: usize,
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\n' | 0x0b | 0x0c)
}

impl<'a> Lexer<'a> {
    pub fn new(src: &'a str) -> Lexer<'a> {
        let src = src.strip_prefix('\u{feff}').unwrap_or(src);
        Lexer { src, pos: 0, line: 1, last_token_line: 1 }
    }

    /// The current line (of the next unread byte).
    pub fn line(&self) -> usize {
        self.line
    }

    /// The line of the last token read: the last line with text when the input has ended.
    pub fn last_token_line(&self) -> usize {
        self.last_token_line
    }

    fn skip_space(&mut self) {
        let bytes = self.src.as_bytes();
        while let Some(&b) = bytes.get(self.pos) {
            if !is_space(b) {
                break;
            }
            if b == b'\n' {
                self.line += 1;
            }
            self.pos += 1;
        }
    }

    /// The next token, or `None` at the end of the text.
    pub fn next_token(&mut self) -> Option<Token<'a>> {
        self.skip_space();
        let bytes = self.src.as_bytes();
        let start = self.pos;
        let first = *bytes.get(start)?;
        if first == b'{' || first == b'}' {
            self.pos += 1;
        } else {
            while let Some(&b) = bytes.get(self.pos) {
                if is_space(b) || b == b'{' || b == b'}' {
                    break;
                }
                self.pos += 1;
            }
        }
        self.last_token_line = self.line;
        Some(Token { text: &self.src[start..self.pos], line: self.line })
    }

    /// The rest of the current line (trimmed), leaving the newline unread. Used for joint names,
    /// which may contain spaces.
    pub fn rest_of_line(&mut self) -> Token<'a> {
        let bytes = self.src.as_bytes();
        let start = self.pos;
        while let Some(&b) = bytes.get(self.pos) {
            if b == b'\n' {
                break;
            }
            self.pos += 1;
        }
        Token { text: self.src[start..self.pos].trim(), line: self.line }
    }

    /// Everything not yet read, and the line it starts on.
    pub fn remainder(&self) -> (&'a str, usize) {
        (&self.src[self.pos..], self.line)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_braces_and_counts_lines() {
        let mut l = Lexer::new("\u{feff}ROOT Hips{\r\n\tOFFSET 1 2 3\n}");
        let texts: Vec<(&str, usize)> = std::iter::from_fn(|| l.next_token()).map(|t| (t.text, t.line)).collect();
        assert_eq!(
            texts,
            vec![("ROOT", 1), ("Hips", 1), ("{", 1), ("OFFSET", 2), ("1", 2), ("2", 2), ("3", 2), ("}", 3)]
        );
    }

    #[test]
    fn rest_of_line_keeps_spaces() {
        let mut l = Lexer::new("JOINT Left Arm \r\n{");
        assert_eq!(l.next_token().map(|t| t.text), Some("JOINT"));
        assert_eq!(l.rest_of_line().text, "Left Arm");
        assert_eq!(l.next_token(), Some(Token { text: "{", line: 2 }));
    }
}
