//! The identity strings 0xC8–0xCE: NUL-terminated ASCII after the echo, at most 32 bytes
//! (microscribe-hci.md §2.4, "String commands").

use super::{HciError, MAX_STRING, PARAM_FORMAT, PRODUCT_ID, Request, check_echo};

/// Decodes `body` (string bytes then NUL) as printable ASCII; `base` is the offset of
/// `body[0]` within the reply, for error locations.
pub(crate) fn decode_string(command: u8, body: &[u8], base: usize) -> Result<String, HciError> {
    let mut text = String::new();
    for (i, &byte) in body.iter().enumerate() {
        match byte {
            0 => return Ok(text),
            0x20..=0x7E if i + 1 < MAX_STRING => text.push(char::from(byte)),
            _ => {
                return Err(HciError::BadString {
                    command,
                    offset: base + i,
                    byte,
                });
            }
        }
    }
    let offset = base + body.len();
    Err(HciError::BadLength {
        command,
        offset,
        expected: body.len() + 1,
        got: body.len(),
    })
}

/// Frames an echo + NUL-terminated string reply.
fn string_reply_len(command: u8, reply: &[u8]) -> Result<Option<usize>, HciError> {
    match reply.iter().skip(1).position(|&b| b == 0) {
        Some(nul) => Ok(Some(nul + 2)),
        None if reply.len() > MAX_STRING => Err(HciError::BadString {
            command,
            offset: MAX_STRING,
            byte: reply[MAX_STRING],
        }),
        None => Ok(None),
    }
}

/// Marker for the seven identity requests, so code can be generic over them.
pub trait IdentityString: Request<Response = String> {
    /// Field name used in logs and `--json` output.
    const FIELD: &'static str;
}

macro_rules! identity_request {
    ($(#[$doc:meta])* $name:ident, $byte:expr, $field:expr, $check:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
        pub struct $name;

        impl Request for $name {
            type Response = String;

            fn command(&self) -> u8 {
                $byte
            }

            fn reply_len(&self, reply: &[u8]) -> Result<Option<usize>, HciError> {
                string_reply_len($byte, reply)
            }

            fn decode(&self, reply: &[u8]) -> Result<String, HciError> {
                check_echo(reply, $byte)?;
                let text = decode_string($byte, &reply[1..], 1)?;
                let check: fn(String) -> Result<String, HciError> = $check;
                check(text)
            }
        }

        impl IdentityString for $name {
            const FIELD: &'static str = $field;
        }
    };
}

identity_request!(
    /// 0xC8 GET_PROD_NAME: "MicroScribe3D" on a real 3DX (§2.4).
    GetProductName, 0xC8, "product_name", Ok
);
identity_request!(
    /// 0xC9 GET_PROD_ID: must be "MSCR"; anything else is refused (§2.4, §2.1 warning).
    GetProductId, 0xC9, "product_id",
    |id| if id == PRODUCT_ID { Ok(id) } else { Err(HciError::WrongProduct { got: id }) }
);
identity_request!(
    /// 0xCA GET_MODEL_NAME: "DX" for a 3DX (§2.4).
    GetModelName, 0xCA, "model", Ok
);
identity_request!(
    /// 0xCB GET_SERNUM: e.g. "40937". It is also the password of the protected commands,
    /// which canter never sends (§2.4).
    GetSerialNumber, 0xCB, "serial", Ok
);
identity_request!(
    /// 0xCC GET_COMMENT: "Standard" or "Standard+Beta"; "Beta" means GET_EXT_PARAMS is
    /// required (§2.4, §6 pitfall 7).
    GetComment, 0xCC, "comment", Ok
);
identity_request!(
    /// 0xCD GET_PRM_FORMAT: must be "Format DH0.5"; other formats are refused (§2.4, §7).
    GetParamFormat, 0xCD, "format",
    |f| if f == PARAM_FORMAT { Ok(f) } else { Err(HciError::UnknownFormat { got: f }) }
);
identity_request!(
    /// 0xCE GET_VERSION: firmware string, "HCI 2.0" on the real 3DX (§2.4).
    GetVersion, 0xCE, "version", Ok
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::digitizer::hci::find_reply;

    #[test]
    fn string_after_noise_is_framed_by_nul() {
        let buf = b"\x01\x7F\xC8MicroScribe3D\0\x83";
        let span = find_reply(&GetProductName, buf).unwrap().unwrap();
        assert_eq!(span.skipped, 2);
        let reply = &buf[span.skipped..span.skipped + span.len];
        assert_eq!(GetProductName.decode(reply).unwrap(), "MicroScribe3D");
    }

    #[test]
    fn partial_string_needs_more() {
        assert_eq!(find_reply(&GetVersion, b"\xCEHCI 2").unwrap(), None);
    }

    #[test]
    fn unknown_format_and_product_are_refused() {
        assert_eq!(
            GetParamFormat.decode(b"\xCDFormat DH1.0\0").unwrap_err(),
            HciError::UnknownFormat {
                got: "Format DH1.0".into()
            }
        );
        assert!(matches!(
            GetProductId.decode(b"\xC9PROB\0"),
            Err(HciError::WrongProduct { .. })
        ));
    }

    #[test]
    fn overlong_or_binary_strings_are_errors() {
        let mut long = vec![0xCC];
        long.extend([b'a'; 40]);
        assert!(GetComment.reply_len(&long).is_err());
        assert_eq!(
            GetComment.decode(b"\xCCab\x90\0").unwrap_err(),
            HciError::BadString {
                command: 0xCC,
                offset: 3,
                byte: 0x90
            }
        );
    }
}
