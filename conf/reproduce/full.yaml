# The full profile: every value of conf/reproduce.yaml (about 100 minutes on 2 cores).
# hev experiment reproduce   (make reproduce)
name: full
