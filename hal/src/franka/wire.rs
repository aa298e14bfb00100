//! Little-endian encoding of the FCI's packed C structs, field by field: a struct declared
//! with [`wire_struct!`] gets its exact packed size and its encoder and decoder from one list
//! of fields, so the three cannot disagree. No `unsafe`, no allocation.

/// What is wrong with bytes that were to be a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// Fewer or more bytes than the message has.
    #[error("{what}: {got} bytes where the message has {expected}")]
    Size {
        /// The message.
        what: &'static str,
        /// Its size on the wire.
        expected: usize,
        /// What arrived.
        got: usize,
    },
    /// A field holds a value its type does not have.
    #[error("{what}: no value {value}")]
    Value {
        /// The field's type.
        what: &'static str,
        /// What it held.
        value: u64,
    },
}

/// Reads fields in order from a byte slice.
pub struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
    what: &'static str,
}

impl<'a> Reader<'a> {
    /// A reader of message `what` in `buf`.
    pub fn new(buf: &'a [u8], what: &'static str) -> Self {
        Self { buf, at: 0, what }
    }

    /// The next `N` bytes.
    pub fn take<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let end = self.at + N;
        let bytes = self.buf.get(self.at..end).ok_or(WireError::Size {
            what: self.what,
            expected: end,
            got: self.buf.len(),
        })?;
        self.at = end;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }
}

/// Writes fields in order into a byte slice sized for the message.
pub struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl<'a> Writer<'a> {
    /// A writer into `buf`, which must hold the whole message (the encoders check it).
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self { buf, at: 0 }
    }

    /// Appends `bytes`.
    pub fn put(&mut self, bytes: &[u8]) {
        self.buf[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }

    /// Bytes written.
    pub fn len(&self) -> usize {
        self.at
    }

    /// Nothing written yet.
    pub fn is_empty(&self) -> bool {
        self.at == 0
    }
}

/// A value with a fixed little-endian, packed encoding.
pub trait Wire: Sized {
    /// Bytes on the wire.
    const SIZE: usize;
    /// Writes the value (the writer has room: see [`Wire::encode`]).
    fn put(&self, w: &mut Writer<'_>);
    /// Reads a value.
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError>;
    /// The value of all-zero bytes.
    fn zero() -> Self;

    /// Encodes into the start of `out`, which must hold `SIZE` bytes; returns `SIZE`.
    fn encode(&self, out: &mut [u8]) -> Result<usize, WireError> {
        if out.len() < Self::SIZE {
            return Err(WireError::Size {
                what: std::any::type_name::<Self>(),
                expected: Self::SIZE,
                got: out.len(),
            });
        }
        let mut w = Writer::new(&mut out[..Self::SIZE]);
        self.put(&mut w);
        Ok(w.len())
    }

    /// Decodes from exactly `SIZE` bytes.
    fn decode(buf: &[u8], what: &'static str) -> Result<Self, WireError> {
        if buf.len() != Self::SIZE {
            return Err(WireError::Size {
                what,
                expected: Self::SIZE,
                got: buf.len(),
            });
        }
        Self::get(&mut Reader::new(buf, what))
    }
}

macro_rules! wire_number {
    ($($t:ty),*) => {$(
        impl Wire for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            fn put(&self, w: &mut Writer<'_>) {
                w.put(&self.to_le_bytes());
            }
            fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
                Ok(<$t>::from_le_bytes(r.take()?))
            }
            fn zero() -> Self {
                0 as $t
            }
        }
    )*};
}
wire_number!(u8, u16, u32, u64, i32, f64);

/// A C++ `bool`: one byte, any value but 0 true (as the robot reads it).
impl Wire for bool {
    const SIZE: usize = 1;
    fn put(&self, w: &mut Writer<'_>) {
        w.put(&[u8::from(*self)]);
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
        Ok(r.take::<1>()?[0] != 0)
    }
    fn zero() -> Self {
        false
    }
}

impl<T: Wire + Copy, const N: usize> Wire for [T; N] {
    const SIZE: usize = N * T::SIZE;
    fn put(&self, w: &mut Writer<'_>) {
        for x in self {
            x.put(w);
        }
    }
    fn get(r: &mut Reader<'_>) -> Result<Self, WireError> {
        let mut out = [T::zero(); N];
        for x in &mut out {
            *x = T::get(r)?;
        }
        Ok(out)
    }
    fn zero() -> Self {
        [T::zero(); N]
    }
}

/// A packed struct: its fields in wire order.
macro_rules! wire_struct {
    ($(#[$m:meta])* pub struct $name:ident { $($(#[$fm:meta])* pub $f:ident : $t:ty,)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $name { $($(#[$fm])* pub $f: $t,)* }
        impl Default for $name {
            /// All zeros, as a C struct zero-initialised.
            fn default() -> Self {
                <Self as $crate::franka::wire::Wire>::zero()
            }
        }
        impl $crate::franka::wire::Wire for $name {
            const SIZE: usize = 0 $(+ <$t as $crate::franka::wire::Wire>::SIZE)*;
            fn put(&self, w: &mut $crate::franka::wire::Writer<'_>) {
                $($crate::franka::wire::Wire::put(&self.$f, w);)*
            }
            fn get(r: &mut $crate::franka::wire::Reader<'_>) -> Result<Self, $crate::franka::wire::WireError> {
                Ok(Self { $($f: $crate::franka::wire::Wire::get(r)?,)* })
            }
            fn zero() -> Self {
                Self { $($f: <$t as $crate::franka::wire::Wire>::zero(),)* }
            }
        }
    };
}

/// A C enum of a given width: an unknown value is an error naming the type.
macro_rules! wire_enum {
    ($(#[$m:meta])* pub enum $name:ident : $repr:ty { $($(#[$vm:meta])* $v:ident = $n:expr,)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
        #[repr($repr)]
        pub enum $name { #[default] $($(#[$vm])* $v = $n,)* }
        impl $crate::franka::wire::Wire for $name {
            const SIZE: usize = std::mem::size_of::<$repr>();
            fn put(&self, w: &mut $crate::franka::wire::Writer<'_>) {
                $crate::franka::wire::Wire::put(&(*self as $repr), w);
            }
            fn get(r: &mut $crate::franka::wire::Reader<'_>) -> Result<Self, $crate::franka::wire::WireError> {
                let v = <$repr as $crate::franka::wire::Wire>::get(r)?;
                match v {
                    $(x if x == $n => Ok($name::$v),)*
                    _ => Err($crate::franka::wire::WireError::Value { what: stringify!($name), value: v as u64 }),
                }
            }
            fn zero() -> Self {
                Self::default()
            }
        }
    };
}

pub(crate) use {wire_enum, wire_struct};
