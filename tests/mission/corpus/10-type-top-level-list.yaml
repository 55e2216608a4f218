# BROKEN: the whole file is a list, not a mapping
# EXPECT: (the whole file)
- name: corpus
- run: {duration_s: 2.0}
