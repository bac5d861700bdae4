//! [`named_enum!`]: the one definition of "an enum chosen by name" (in configs, on command
//! lines, in checkpoints) that the crates above share: `ALL`, `name`, `Display` and `FromStr`
//! from one table of names.

/// For a fieldless enum `$ty`, from one table `Variant => "name"`: `$ty::ALL` (in the table's
/// order), `$ty::name`, `Display` (the name) and `FromStr` (by name, or ignoring ASCII case with
/// `ignore_case`), whose error (a `String`) names the value and lists the names. `$what` says
/// what the enum is in that error (`unknown backbone `x`; expected one of ...`).
#[macro_export]
macro_rules! named_enum {
    ($ty:ident, $what:literal $(, $ignore_case:ident)? { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $ty {
            /// Every variant.
            pub const ALL: [$ty; [$($name),+].len()] = [$($ty::$variant),+];

            /// The name used in configs, on the command line and in messages.
            pub fn name(self) -> &'static str {
                match self {
                    $($ty::$variant => $name,)+
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl ::std::str::FromStr for $ty {
            type Err = String;

            fn from_str(s: &str) -> Result<Self, String> {
                let matches = |name: &str| {
                    $crate::named_enum!(@cmp name, s $(, $ignore_case)?)
                };
                $ty::ALL.into_iter().find(|v| matches(v.name())).ok_or_else(|| {
                    let names: Vec<&str> = $ty::ALL.iter().map(|v| v.name()).collect();
                    format!(
                        "unknown {} `{s}`; expected one of {}",
                        $what,
                        names.join(", ")
                    )
                })
            }
        }
    };
    (@cmp $name:ident, $s:ident) => {
        $name == $s
    };
    (@cmp $name:ident, $s:ident, ignore_case) => {
        $name.eq_ignore_ascii_case($s)
    };
}

#[cfg(test)]
mod tests {
    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Fruit {
        Apple,
        Pear,
    }
    crate::named_enum!(Fruit, "fruit" { Apple => "apple", Pear => "Pear" });

    #[derive(Clone, Copy, Debug, PartialEq)]
    enum Loose {
        Big,
    }
    crate::named_enum!(Loose, "size", ignore_case { Big => "Big" });

    #[test]
    fn names_parse_back_and_errors_list_them() {
        assert_eq!(Fruit::ALL, [Fruit::Apple, Fruit::Pear]);
        assert_eq!(Fruit::Pear.to_string(), "Pear");
        assert_eq!("apple".parse::<Fruit>(), Ok(Fruit::Apple));
        assert_eq!(
            "pear".parse::<Fruit>(),
            Err("unknown fruit `pear`; expected one of apple, Pear".to_string())
        );
        assert_eq!("bIG".parse::<Loose>(), Ok(Loose::Big));
    }
}
