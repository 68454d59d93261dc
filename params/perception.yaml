# Perception front end (crate `perception`): RGB(-D) frame -> object instances.
# ROS 2 parameter file. Relative paths resolve against the repository root (the folder
# above params/). An empty model path switches that role off.
perception:
  ros__parameters:
    detector: centernet          # centernet (closed-set COCO-80) | grounding_dino (tag-prompted) | ground_truth (simulator ids)
    box_threshold: 0.40          # Grounding DINO box threshold (paper's run script: 0.40)
    text_threshold: 0.32         # Grounding DINO token threshold for phrases (paper's run script: 0.32)
    nms_iou_threshold: 0.5       # IoU above which the lower-scored same-label box is dropped
    nms_class_agnostic: false    # true: NMS across labels too
    max_detections: 50           # most detections kept per frame
    min_mask_px: 50              # detections (and ground-truth ids) with smaller masks are dropped
    depth_band_m: 0.35           # without SAM: keep box pixels within this depth of the box's median depth
    embed_mask_crops: false      # false: embed box crops (paper's run script); true: masked crops on black
    workers: 2                   # frames a map build perceives at once, each on its own thread with its own models (x memory of the models); 2 single-threaded CenterNets beat 1 two-threaded on 2 cores; 1 = one perception thread beside fusion
    intra_threads: 1             # ONNX Runtime intra-op threads per session; 1 with workers: 2 keeps one session per core; 0 = one per core
    inter_threads: 0             # ONNX Runtime inter-op threads; 0 = sequential node execution (CenterNet is one chain, nothing to overlap)
    ort_spinning: false          # idle ORT pool threads sleep instead of spinning (spinning steals the core that decode and fusion run on)
    graph_optimization: all      # disable | basic | extended | all (ORT's default; NCHWc layouts on the CPU)
    execution_provider: cpu      # cpu | cuda | tensorrt; a provider missing from the loaded library falls back to the CPU with a warning
    device_id: 0                 # GPU index for cuda and tensorrt
    keep_labels: []              # only these labels are kept; empty = all

    tagger:                      # RAM-style multi-label tagger, prompts Grounding DINO
      model_path: ""             # ONNX: input `image` [1,3,S,S] ImageNet-normalised -> `tag_logits` [1,T]; empty = off
      tags_path: ""              # tag list, one per line, index = logit index
      input_size_px: 384         # RAM input side (a static graph size wins)
      threshold: 0.68            # sigmoid probability above which a tag is kept
      drop_tags: []              # dropped on top of the built-in wall, floor, ceiling, office
      add_classes: []            # always added to the prompt (e.g. [chair, sofa, tv])

    grounding_dino:              # text-prompted detector, original ONNX export contract
      model_path: ""             # inputs img, input_ids, attention_mask, position_ids, token_type_ids, text_token_mask -> logits, boxes
      tokenizer_path: ""         # bert-base-uncased tokenizer.json; empty = the MiniLM folder's (same vocabulary)
      input_height_px: 800       # input height (a static graph size wins)
      input_width_px: 1200       # input width (a static graph size wins)
      max_text_len: 256          # prompt length limit in tokens

    centernet:                   # closed-set detector (the one real model here)
      model_path: ../shared/models/centernet/centernet_mobilenetv3_coco80.onnx   # NHWC [1,512,512,3] RGB 0..255 -> tower_0/detections [1,100,6]
      labels_path: ../shared/models/centernet/labels.txt                        # 80 COCO names, index = class id
      input_size_px: 512         # square input side
      score_threshold: 0.25      # CenterNet scores true objects at 0.3..0.55

    sam:                         # segmenter; empty = box mask refined by depth
      encoder_path: ""           # ONNX: `image` [1,3,1024,1024] -> `image_embeddings` [1,256,64,64]
      decoder_path: ""           # official SAM ONNX export (point_coords, point_labels, mask_input, has_mask_input, orig_im_size)
      input_size_px: 1024        # encoder long side (a static graph size wins)

    clip_image:                  # CLIP image tower on box crops
      model_path: ""             # ONNX: `pixel_values` [N,3,224,224] -> `image_embeds` [N,D]; empty = off
      input_size_px: 224         # centre-crop side
      resize_px: 224             # shortest side after bicubic resize

    clip_text:                   # CLIP text tower (label and query text)
      model_path: ""             # ONNX: `input_ids` [N,77] (+ `attention_mask`) -> `text_embeds` [N,D]; empty = MiniLM
      context_length: 77         # tokens per text

    dinov2:                      # DINOv2 CLS embedding of box crops
      model_path: ""             # ONNX: `pixel_values` -> `last_hidden_state` (+ `pooler_output`); empty = off
      input_size_px: 224         # centre-crop side
      resize_px: 256             # shortest side after bicubic resize

    minilm:                      # all-MiniLM-L6-v2 label text embeddings when no CLIP text tower
      model_dir: ""              # empty = $O3DSIM_HOME/minilm (scripts/fetch_minilm.sh)
      enabled: true              # false = no label text embeddings
