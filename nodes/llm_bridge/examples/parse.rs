//! Print the JSON program the rule parser makes of each argument (or the error).
//!
//! `cargo run -p llm_bridge --example parse -- "go to the second chair from the left"`

use llm_bridge::RuleParser;

fn main() {
    let parser = RuleParser::default();
    for text in std::env::args().skip(1) {
        match parser.parse(&text) {
            Ok(program) => match serde_json::to_string(&program) {
                Ok(json) => println!("{text}\n  => {json}"),
                Err(e) => println!("{text}\n  !! {e}"),
            },
            Err(e) => println!("{text}\n  !! {e}"),
        }
    }
}
