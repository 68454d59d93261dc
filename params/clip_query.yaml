# clip_query: text -> embedding -> cosine vs every instance -> ranked list with an ABSOLUTE threshold.
# Defaults match clip_query::QueryParams. Thresholds are model dependent: calibrate per model.
clip_query:
  ros__parameters:
    map_path: ""                   # [path] .o3dsim map whose instances are ranked (read once at start)
    frame_id: map                  # [frame] frame of the published QueryResult
    service_mapping: auto          # [auto|enhanced|cyclone|basic] request/reply wire mapping of /o3dsim/query (auto: from RMW_IMPLEMENTATION, cyclonedds -> cyclone, else enhanced)
    embedding_space: auto          # [auto|clip|text|lexical] auto = clip if the map has CLIP image embeddings and a CLIP text tower is configured, else text
    clip_text_model_path: ""       # [path] CLIP text tower ONNX (empty = no clip space)
    minilm_model_dir: ""           # [path] MiniLM folder for the text space (empty = $O3DSIM_HOME/minilm)
    clip_threshold: 0.24           # [cosine] minimum text-image cosine for a match in the clip space
    text_threshold: 0.57           # [cosine] minimum text-label cosine for a match in the text space (all-MiniLM-L6-v2; docs/grounding_calibration.md)
    lexical_threshold: 0.5         # [0..1] minimum label-word overlap in the lexical fallback
    lexical_bonus: 0.02            # [score] ranking-only bonus when the label words occur in the query (never decides a match)
    clip_prompt_template: "a photo of a {}"  # [text] prompt for the CLIP text tower, {} = query
    max_results: 10                # [instances] length of the ranked list (0 = all)
    places_by_label_only: true     # [bool] "the kitchen", "the corner of the room" (place / room-part head nouns) match only instances labelled so, never furniture by similarity
