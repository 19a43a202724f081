//! Keys as text: the fixed-size keys of the swarm's key files (the swarm key, a member's
//! signing seed, the members' public keys) are written as lowercase hex and read back
//! strictly, in either case, the same way for every file.

/// Why a text is not the hex of a key of the expected size.
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq, Eq)]
pub enum HexError {
    #[error("{expected} hex digits expected, found {found} characters")]
    WrongLength { expected: usize, found: usize },
    #[error("bad hex digit at position {position}")]
    NotHex { position: usize },
}

/// `bytes` as lowercase hex, two digits a byte.
pub fn encode(bytes: &[u8]) -> String {
    hex::encode(bytes)
}

/// The `N` bytes that `text` spells in exactly `2 N` hex digits (either case); surrounding
/// whitespace (a key file's newline) is ignored.
pub fn decode<const N: usize>(text: &str) -> Result<[u8; N], HexError> {
    let text = text.trim();
    let wrong_length = || HexError::WrongLength {
        expected: 2 * N,
        found: text.chars().count(),
    };
    // Non-ASCII text is refused by its length in characters, not in bytes.
    if text.len() != 2 * N || !text.is_ascii() {
        return Err(wrong_length());
    }
    let mut out = [0u8; N];
    hex::decode_to_slice(text, &mut out).map_err(|e| match e {
        hex::FromHexError::InvalidHexCharacter { index, .. } => {
            HexError::NotHex { position: index }
        }
        hex::FromHexError::OddLength | hex::FromHexError::InvalidStringLength => wrong_length(),
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip_and_bad_text_names_its_fault() {
        let bytes = [0x00, 0x1f, 0xa0, 0xff];
        assert_eq!(encode(&bytes), "001fa0ff");
        assert_eq!(decode::<4>(" 001FA0ff\n"), Ok(bytes));
        assert_eq!(
            decode::<4>("001fa0f"),
            Err(HexError::WrongLength {
                expected: 8,
                found: 7
            })
        );
        assert_eq!(
            decode::<4>(&"é".repeat(4)),
            Err(HexError::WrongLength {
                expected: 8,
                found: 4
            })
        );
        // The position of the bad digit itself, first or second of its pair; a sign is no
        // digit.
        assert_eq!(
            decode::<4>("001fa0fg"),
            Err(HexError::NotHex { position: 7 })
        );
        assert_eq!(
            decode::<4>("+01fa0ff"),
            Err(HexError::NotHex { position: 0 })
        );
    }
}
