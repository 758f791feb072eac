# Easy-Poly's life-cycle adjustment (LM), as a layer over fastpoly for the ablation:
# the score-filter thresholds, the confidence-based score decay, max_age 20 for every class
# and the Bicycle geometry 0.6 / 0.3 (paper, "Life-cycle Adjustment" and its parameter table).
preprocess:
  score_threshold:
    {bicycle: 0.14, bus: 0.12, car: 0.16, motorcycle: 0.16, pedestrian: 0.13, trailer: 0.13,
     truck: 0.0}

motion:
  bicycle: {wheelbase_ratio: 0.6, rear_ratio: 0.3}

lifecycle:
  max_age: 20
  score_predict:
    # The paper's rates are Fast-Poly's "score_decay" list, which Fast-Poly subtracts in its
    # "Minus" mode; read as multipliers (Fast-Poly's default "Normal" rule with the paper's
    # values) they were better in every one of the ten best robust-tuning trials on the train
    # data, where both readings were searched, and on the four train conditions at fastpoly's
    # other settings (README, "Reading the paper"). The preset multiplies.
    mode: multiply
    decay:
      {bicycle: 0.24, bus: 0.24, car: 0.26, motorcycle: 0.28, pedestrian: 0.18, trailer: 0.22,
       truck: 0.28}
