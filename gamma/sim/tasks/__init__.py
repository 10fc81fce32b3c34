"""Tasks on a robot in a generated episode: the pick task and the grasp sources it uses."""
