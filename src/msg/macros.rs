//! The two declaration macros of the message layer: `message!` (a message struct with its
//! encoding) and `channels!` (the channel table and everything derived from it).

/// Declares a message struct, its serde (for reading, and the reference encoding tests compare
/// with) and its [`wire::Wire`] encoding: a named map of its fields in declaration order, the
/// bytes rmp-serde's `write_named` writes. A field marked `=> omitted_when_empty` (an
/// [`wire::Omittable`]: an `Option`, a `bool`, an `f64`) is left out of the map when none,
/// false or 0, and defaults when absent on reading. The struct also lists its fields
/// (`FIELDS`, `OMITTED_WHEN_EMPTY`), which the schema test checks against its JSON Schema.
///
/// Only doc comments and one `derive` are accepted on the struct, and only doc comments on
/// fields: a serde attribute (rename, skip, flatten) would make serde and `Wire` disagree.
macro_rules! message {
    (@present $v:expr) => { true };
    (@present $v:expr, omitted_when_empty) => { !$crate::msg::wire::Omittable::omitted($v) };
    (@first $e:expr, omitted_when_empty) => { $e };
    (
        $(#[doc = $doc:literal])*
        #[derive($($derive:ident),* $(,)?)]
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])*
                pub $field:ident : $fty:ty $(=> $omit:ident)?,
            )*
        }
    ) => {
        $(#[doc = $doc])*
        #[derive($($derive,)* ::serde::Serialize, ::serde::Deserialize)]
        pub struct $name {
            $(
                $(#[doc = $fdoc])*
                $(
                    #[doc = concat!("\n\n(`", stringify!($omit), "`)")]
                    #[serde(default, skip_serializing_if = "crate::msg::wire::Omittable::omitted")]
                )?
                pub $field: $fty,
            )*
        }

        impl $name {
            /// The fields' names, in the order they are encoded.
            pub const FIELDS: &'static [&'static str] = &[$(stringify!($field)),*];
            /// The fields left out of the encoding when empty.
            pub const OMITTED_WHEN_EMPTY: &'static [&'static str] =
                &[$($(message!(@first stringify!($field), $omit),)?)*];
        }

        impl $crate::msg::wire::Wire for $name {
            fn max_size(&self) -> usize {
                $crate::msg::wire::MAX_HEADER
                    $(+ 1 + stringify!($field).len() + $crate::msg::wire::Wire::max_size(&self.$field))*
            }

            #[inline]
            fn wire(&self, out: &mut $crate::msg::wire::Out<'_>) {
                let n = 0usize $(+ usize::from(message!(@present &self.$field $(, $omit)?)))*;
                $crate::msg::wire::map(out, n);
                $(
                    if message!(@present &self.$field $(, $omit)?) {
                        $crate::msg::wire::field!(out, stringify!($field), &self.$field);
                    }
                )*
            }
        }
    };
}

/// One declaration per channel: its variant (in [`Channel`] and [`Message`]) with the
/// message struct, its index (the order channels are registered in a file), topic, schema
/// name and schema file in `schemas/`. The macro yields [`Channel`], [`ALL_CHANNELS`],
/// [`CHANNELS`], [`SCHEMAS`] (embedded at build time), [`Message`] with its
/// [`Message::channel`], [`Message::encode`] (the [`wire::Wire`] encoding the struct's
/// `message!` declaration derives) and [`Message::decode`], and each channel's fields
/// ([`Channel::fields`]), which the schema test checks against the channel's JSON Schema.
macro_rules! channels {
    ($( $(#[$doc:meta])* $variant:ident($ty:ty) = $idx:literal, $topic:literal, $schema:literal, $file:literal; )*) => {
        /// Index of each channel in [`CHANNELS`].
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
        pub enum Channel {
            $($variant = $idx,)*
        }

        /// How many channels there are.
        pub const NUM_CHANNELS: usize = [$(stringify!($variant)),*].len();

        /// Every channel, in [`CHANNELS`] order (index = `Channel as usize`).
        pub const ALL_CHANNELS: [Channel; NUM_CHANNELS] = [$(Channel::$variant,)*];

        /// The channels, in the order they are registered in a file.
        pub const CHANNELS: &[ChannelSpec] = &[
            $(ChannelSpec { topic: $topic, schema: $schema, file: $file },)*
        ];

        /// The JSON Schema text of each channel, in [`CHANNELS`] order, embedded at build time.
        pub const SCHEMAS: &[&str] = &[$(include_str!(concat!("../schemas/", $file)),)*];

        /// One message handed to a sink (`core::world::Sink`), by reference (the recorder
        /// writes the next `/sim/step` into the same buffers; a sink that keeps one clones
        /// it): one variant per recorded channel.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Message {
            $($(#[$doc])* $variant($ty),)*
        }

        impl Message {
            /// The channel the message goes to.
            pub fn channel(&self) -> Channel {
                match self {
                    $(Message::$variant(_) => Channel::$variant,)*
                }
            }

            /// Appends the message's encoding (what every recording holds) and returns its
            /// channel.
            pub fn encode(&self, out: &mut Vec<u8>) -> Channel {
                match self {
                    $(Message::$variant(m) => wire::append(m, out),)*
                }
                self.channel()
            }

            /// Appends the message as rmp-serde's named map: the same bytes as
            /// [`Message::encode`], by serde (the reference the encoding is tested against).
            pub fn write_named(&self, out: &mut Vec<u8>) -> Result<(), rmp_serde::encode::Error> {
                match self {
                    $(Message::$variant(m) => rmp_serde::encode::write_named(out, m),)*
                }
            }

            /// Decodes a message of `channel`.
            pub fn decode(channel: Channel, data: &[u8]) -> Result<Message, rmp_serde::decode::Error> {
                Ok(match channel {
                    $(Channel::$variant => Message::$variant(rmp_serde::from_slice(data)?),)*
                })
            }
        }

        impl Channel {
            /// The fields of the channel's message, in encoding order (from its declaration).
            pub fn fields(self) -> &'static [&'static str] {
                match self {
                    $(Channel::$variant => <$ty>::FIELDS,)*
                }
            }

            /// The fields its encoding leaves out when empty.
            pub fn omitted_when_empty(self) -> &'static [&'static str] {
                match self {
                    $(Channel::$variant => <$ty>::OMITTED_WHEN_EMPTY,)*
                }
            }
        }
    };
}
