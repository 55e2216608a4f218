# BROKEN: nothing but comments: an empty mission
# EXPECT: (the whole file)
# name: corpus
