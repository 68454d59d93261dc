//! One phrase ("the second chair from the left", "the plant closest to the tv") to one instance:
//! the rule parser's reference and the resolver, as every query side does it.

use thiserror::Error;

use crate::parser::{ParseError, RuleParser};
use crate::program::Reference;
use crate::resolve::{InstanceResolver, ResolveError, Resolved, Resolver};
use crate::scene::{SceneObject, Viewpoint};

/// Why a phrase names no single instance.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum GroundError {
    /// The words are not a reference the parser reads.
    #[error("{0}")]
    Parse(#[from] ParseError),
    /// No instance, or several, or a relation that names none (the resolver's reason, e.g.
    /// "no instance matches 'unicorn'" or "there are only 4 chairs").
    #[error("{0}")]
    Resolve(#[from] ResolveError),
}

/// The parser and resolver for noun phrases (the llm_bridge resolves each step's reference
/// with the same two).
pub struct PhraseGrounder {
    parser: RuleParser,
    resolver: Resolver,
}

impl PhraseGrounder {
    /// A grounder with the default rule parser and `resolver` (see [`resolver_for`]).
    pub fn new(resolver: Resolver) -> Self {
        Self { parser: RuleParser::default(), resolver }
    }

    /// The instance `phrase` means among `objects`, egocentric words measured from `viewer`.
    /// The phrase is read as the command "go to <phrase>" (or as itself when it already is a
    /// one-target command), so a goal request and an llm_bridge command with the same words name
    /// the same instance; words no command rule reads are parsed leniently as a reference.
    pub fn ground(&self, phrase: &str, objects: &[SceneObject], viewer: &Viewpoint) -> Result<Resolved, GroundError> {
        let reference = self.reference(phrase)?;
        Ok(self.resolver.resolve(&reference, objects, viewer)?)
    }

    /// The one reference of `phrase` (see [`PhraseGrounder::ground`]).
    pub fn reference(&self, phrase: &str) -> Result<Reference, GroundError> {
        let single = |text: &str| match self.parser.parse(text) {
            Ok(program) if program.len() == 1 => match program[0].references().as_slice() {
                [one] => Some((*one).clone()),
                _ => None,
            },
            _ => None,
        };
        if let Some(r) = single(phrase).or_else(|| single(&format!("go to {}", phrase.trim()))) {
            return Ok(r);
        }
        Ok(self.parser.parse_reference_lenient(phrase)?)
    }
}

/// The instance resolver of `map`: labels only (`query_space: labels`), or labels and then the
/// text query in the space clip_query's one rule picks for the map (`auto`; labels alone when
/// no encoder fits the map's embeddings). `matcher` and `config` are the resolver parameters
/// (`params/llm_bridge.yaml`).
#[cfg(feature = "models")]
pub fn resolver_for(
    map: &o3dsim_msgs::map::Map,
    matcher: &crate::LabelMatcher,
    config: &crate::ResolverConfig,
    query_space: &str,
    models: &mut clip_query::models::TextModels,
) -> Result<Resolver, String> {
    let labels_only = || Resolver::new(Box::new(matcher.clone()), config.clone());
    match query_space {
        "labels" => return Ok(labels_only()),
        "auto" => {}
        other => return Err(format!("query_space {other:?} is not auto or labels")),
    }
    match models.choose(map, None).map_err(|e| e.to_string())? {
        (space, Some(encoder)) => {
            tracing::info!(space = space.name(), "instances matched by label, then by text query against the map");
            let matcher = crate::QueryMatcher::new(
                matcher.clone(),
                Box::new(encoder),
                map,
                space,
                clip_query::QueryParams::default(),
            );
            Ok(Resolver::new(Box::new(matcher), config.clone()))
        }
        (_, None) => Ok(labels_only()),
    }
}
