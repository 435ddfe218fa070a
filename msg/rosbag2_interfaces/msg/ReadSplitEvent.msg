# Emitted when a split bag moves on to its next file
string closed_file  # full path of the file just closed
string opened_file  # full path of the file opened next
string node_name    # fully qualified name of the node that sent this
