# Opens one demonstration episode; every message until the matching EpisodeEnd belongs to it.
builtin_interfaces/Time stamp
string episode_id
# How the episode was made: static, bolt-shift, obstacle; or a free name for real robot logs.
string scenario
# The global seed and the episode's index under it (regenerates the episode alone).
uint64 seed
uint64 episode_index
# The scenario's sigma in millimetres (bolt shift or obstacle spread); 0 when unused.
float64 sigma_mm
# For static episodes, the requested type (AI, API, AMI, APMI); empty otherwise.
string requested_type
