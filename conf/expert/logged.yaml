# Expert actions: the engine-power channel logged with the trip (ingested 10 Hz sample logs carry
# p_engine_w, the default `expert.channel`).
source: logged
