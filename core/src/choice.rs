//! A closed set of named values with each name written once: [`choice!`](crate::choice!) makes the enum, its
//! `ALL` and `name`, `Display`, `FromStr`, serde by name and clap's `ValueEnum` (so a flag lists
//! and checks its values) from one list.

#[doc(hidden)]
pub mod private {
    pub use clap;
    pub use serde;
}

/// `choice! { /// doc  pub enum Period, "period" { Train => "train", Test => "test" | "t", } }`:
/// the names after `|` are aliases that parse to the variant but are never printed.
#[macro_export]
macro_rules! choice {
    ($(#[$m:meta])* $vis:vis enum $name:ident, $what:literal { $($(#[$vm:meta])* $v:ident => $label:literal $(| $alias:literal)*,)* }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name {
            $($(#[$vm])* $v,)*
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$v,)*];

            pub fn name(self) -> &'static str {
                match self {
                    $($name::$v => $label,)*
                }
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> ::std::result::Result<Self, String> {
                match s {
                    $($label $(| $alias)* => Ok($name::$v),)*
                    _ => Err(format!("unknown {} '{s}' ({})", $what, [$($label),*].join(", "))),
                }
            }
        }

        impl $crate::choice::private::clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                Self::ALL
            }
            fn to_possible_value(&self) -> Option<$crate::choice::private::clap::builder::PossibleValue> {
                Some(match self {
                    $($name::$v => $crate::choice::private::clap::builder::PossibleValue::new($label)$(.alias($alias))*,)*
                })
            }
        }

        impl $crate::choice::private::serde::Serialize for $name {
            fn serialize<S: $crate::choice::private::serde::Serializer>(&self, s: S) -> ::std::result::Result<S::Ok, S::Error> {
                s.serialize_str(self.name())
            }
        }

        impl<'de> $crate::choice::private::serde::Deserialize<'de> for $name {
            fn deserialize<D: $crate::choice::private::serde::Deserializer<'de>>(d: D) -> ::std::result::Result<Self, D::Error> {
                let s = <String as $crate::choice::private::serde::Deserialize>::deserialize(d)?;
                s.parse().map_err(<D::Error as $crate::choice::private::serde::de::Error>::custom)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    crate::choice! {
        enum Fruit, "fruit" {
            Apple => "apple",
            BloodOrange => "blood-orange" | "orange",
        }
    }

    /// Every way in and out of a choice goes by the one list: names, aliases, clap and serde.
    #[test]
    fn a_choice_parses_prints_and_serialises_by_its_names() {
        use clap::ValueEnum;
        assert_eq!("blood-orange".parse::<Fruit>(), Ok(Fruit::BloodOrange));
        assert_eq!("orange".parse::<Fruit>(), Ok(Fruit::BloodOrange));
        assert_eq!(Fruit::BloodOrange.to_string(), "blood-orange");
        assert_eq!("pear".parse::<Fruit>(), Err("unknown fruit 'pear' (apple, blood-orange)".to_string()));
        assert_eq!(Fruit::from_str("orange", false), Ok(Fruit::BloodOrange));
        let names: Vec<String> = Fruit::value_variants().iter().map(|f| f.to_possible_value().unwrap().get_name().to_string()).collect();
        assert_eq!(names, ["apple", "blood-orange"]);
        assert_eq!(serde_json::to_string(&Fruit::Apple).unwrap(), "\"apple\"");
        assert_eq!(serde_json::from_str::<Fruit>("\"blood-orange\"").unwrap(), Fruit::BloodOrange);
        let e = serde_json::from_str::<Fruit>("\"kiwi\"").unwrap_err().to_string();
        assert!(e.contains("unknown fruit 'kiwi'"), "{e}");
    }
}
