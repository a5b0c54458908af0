# Cost weights of the h-BiRRT heuristics (paper Eqs. 11, 13, 14, 15). All zero = planner defaults.
float64 beta_e              # goal efficiency weight [1]
float64 beta_c              # goal comfort weight [1]
float64 gamma_c             # edge comfort weight [1]
