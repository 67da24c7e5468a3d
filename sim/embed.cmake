# Writes OUT, a C++ file defining farm::sim::detail::<NAME> (default kBuiltinVocabulary) with the
# bytes of IN.
if(NOT DEFINED NAME)
  set(NAME kBuiltinVocabulary)
endif()
file(READ ${IN} text)
get_filename_component(label ${IN} NAME)
file(WRITE ${OUT} "// Generated from ${label} by sim/embed.cmake. Do not edit.\n"
  "#include <string_view>\nnamespace farm::sim::detail {\n"
  "extern const std::string_view ${NAME};\n"
  "const std::string_view ${NAME} = R\"farmjson(${text})farmjson\";\n}\n")
