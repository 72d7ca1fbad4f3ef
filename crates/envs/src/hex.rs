//! Hex text for exact binary state inside JSON checkpoints (JSON numbers cannot hold
//! infinities, and text floats need not round-trip bit for bit).

pub(crate) fn encode(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(DIGITS[(b >> 4) as usize] as char);
        s.push(DIGITS[(b & 15) as usize] as char);
    }
    s
}

pub(crate) fn decode(s: &str) -> Result<Vec<u8>, String> {
    if s.len() % 2 != 0 {
        return Err("the saved state has an odd number of hex digits".into());
    }
    let digit = |c: u8| match c {
        b'0'..=b'9' => Ok(c - b'0'),
        b'a'..=b'f' => Ok(c - b'a' + 10),
        _ => Err(format!(
            "`{}` is not a hex digit in the saved state",
            c as char
        )),
    };
    s.as_bytes()
        .chunks(2)
        .map(|p| Ok(digit(p[0])? << 4 | digit(p[1])?))
        .collect()
}

/// `f64`s as their little-endian bits.
#[cfg_attr(not(feature = "mujoco"), allow(dead_code))]
pub(crate) fn encode_f64(v: &[f64]) -> String {
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    encode(&bytes)
}

#[cfg_attr(not(feature = "mujoco"), allow(dead_code))]
pub(crate) fn decode_f64(s: &str) -> Result<Vec<f64>, String> {
    let bytes = decode(s)?;
    if bytes.len() % 8 != 0 {
        return Err("the saved state's length is not a whole number of f64s".into());
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect())
}

#[cfg(test)]
mod tests {
    #[test]
    fn hex_round_trips_bytes_and_f64_bits() {
        let b = [0u8, 1, 127, 128, 255];
        assert_eq!(super::decode(&super::encode(&b)).unwrap(), b);
        let v = [0.1, -0.0, f64::INFINITY, 1e-310];
        let back = super::decode_f64(&super::encode_f64(&v)).unwrap();
        assert!(v.iter().zip(&back).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(super::decode("abc").is_err());
        assert!(super::decode("zz").is_err());
        assert!(super::decode_f64("00").is_err());
    }
}
