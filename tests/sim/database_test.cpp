// The action database: strict parsing, errors that name the file, the field and the value.

#include <fstream>

#include <gtest/gtest.h>

#include <farm/base/io.h>
#include <farm/base/json.h>
#include <farm/sim/database.h>

namespace farm::sim {
namespace {

std::string wrap_unit(const std::string& channels, const std::string& extra = "") {
  return R"({"format": "actionfarm.actions", "version": 1, "units": [{"name": "u", "type": "joint", )" +
         extra + R"("channels": {)" + channels + R"(}}]})";
}

// Parsing `text` fails and the message mentions every `needle`.
void expect_error(const std::string& text, std::initializer_list<const char*> needles) {
  Result<Database> db = parse_database(text, "bad.json");
  ASSERT_FALSE(db.ok()) << text;
  std::string msg = db.error().what();
  EXPECT_EQ(msg.find('\n'), std::string::npos) << "one line: " << msg;
  EXPECT_EQ(msg.rfind("bad.json", 0), 0u) << msg;
  for (const char* n : needles)
    EXPECT_NE(msg.find(n), std::string::npos) << "'" << n << "' in: " << msg;
}

// Every JSON reader (databases, specs, maps, motions, cameras) parses through parse_json().
TEST(Json, MalformedTextSaysWhereAndWhat) {
  auto error_of = [](std::string_view text) {
    Result<nlohmann::json> j = parse_json(text, "x.json");
    return j.ok() ? std::string("(parsed)") : j.error().what();
  };
  EXPECT_EQ(error_of("{\n  \"a\": 1,\n  }"),
            "x.json: malformed JSON: line 3, column 3: syntax error while parsing object key - "
            "unexpected '}'; expected string literal");
  EXPECT_EQ(error_of("[1, 2"),
            "x.json: malformed JSON: line 1, column 6: syntax error while parsing array - "
            "unexpected end of input; expected ']'");
  EXPECT_EQ(error_of(R"({"seed": -1e400})"),
            "x.json: malformed JSON: number overflow parsing '-1e400'");
  // A control character in the offending token stays on the one line.
  EXPECT_EQ(error_of("{\"a\": tru\ne}").find('\n'), std::string::npos)
      << error_of("{\"a\": tru\ne}");
  Result<nlohmann::json> ok = parse_json(R"({"a": [1, 2.5, "b"]})", "x.json");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ((*ok)["a"][1].get<double>(), 2.5);
}

TEST(Database, RejectsMalformedInput) {
  expect_error("{not json", {"malformed JSON"});
  // A number beyond double's range is a different exception in nlohmann::json (found by
  // tests/fuzz/fuzz_database: it escaped and aborted the process).
  expect_error(R"({"format": "actionfarm.actions", "version": 1e999})",
               {"malformed JSON", "number overflow", "1e999"});
  expect_error(R"({"format": "x", "version": 1})", {"format", "\"x\""});
  expect_error(R"({"format": "actionfarm.actions", "version": 2})", {"version", "2"});
  expect_error(R"({"format": "actionfarm.actions", "version": 1, "colour": 3})",
               {"colour", "unknown key"});
  expect_error(
      wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": -1}]})"),
      {"units[0].channels.l_knee.flexion.segments[0].duration_s", "-1"});
  expect_error(wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 0}]})"),
               {"duration_s", "0"});
  // Durations past kMaxDurationS (600 s) are refused at parse time: an action of 1e308 s made
  // every later step allocate without bound (issue 18).
  expect_error(
      wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 601}]})"),
      {"segments[0].duration_s", "601", "(0, 600]"});
  expect_error(wrap_unit(R"("l_knee.flexion": {"segments": [{"silence_s": 1e9}]})"),
               {"segments[0].silence_s", "(0, 600]"});
  expect_error(R"({"format": "actionfarm.actions", "version": 1, "units": [],
                   "actions": [{"name": "a", "duration_s": 1e308, "units": []}]})",
               {"actions[0].duration_s", "1e+308", "(0, 600]"});
  expect_error(
      wrap_unit(
          R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 1, "T": 1.2}]})"),
      {"segments[0].T", "1.2", "(0, 1)"});
  expect_error(
      wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 1, "T": 0}]})"),
      {"T", "0"});
  expect_error(
      wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": 200, "duration_s": 1}]})"),
      {"l_knee.flexion", "200", "range"});
  expect_error(wrap_unit(R"("l_knee.flexion": {"start": -5, "segments": [{"silence_s": 1}]})"),
               {"l_knee.flexion.start", "-5"});
  expect_error(wrap_unit(R"("l_knee.twist": {"segments": [{"silence_s": 1}]})"),
               {"l_knee.twist", "unknown DOF"});
  expect_error(
      wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": "ten", "duration_s": 1}]})"),
      {"amplitude", "\"ten\""});
  expect_error(
      wrap_unit(
          R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 1, "shape": "cubic"}]})"),
      {"shape", "cubic"});
  expect_error(wrap_unit(R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 1}]})",
                         R"("periodic": true, )"),
               {"periodic", "10"});
  expect_error(
      wrap_unit(
          R"("l_knee.flexion": {"segments": [{"silence_s": 1}]}, "r_knee.flexion": {"segments": [{"silence_s": 1}]})"),
      {"joint unit"});
  expect_error(
      R"({"format": "actionfarm.actions", "version": 1, "actions": [{"name": "a", "duration_s": 0}]})",
      {"actions[0].duration_s", "0"});
  expect_error(
      R"({"format": "actionfarm.actions", "version": 1, "actions": [{"name": "a", "duration_s": 1, "mirror_probability": 1.5}]})",
      {"actions[0].mirror_probability", "1.5", "[0, 1]"});
  expect_error(
      R"({"format": "actionfarm.actions", "version": 1, "actions": [{"name": "a", "duration_s": 1, "mirror_probability": "often"}]})",
      {"actions[0].mirror_probability", "\"often\""});
  expect_error(
      R"({"format": "actionfarm.actions", "version": 1, "actions": [{"name": "a", "duration_s": 1, "pose": {"l_elbow.flexion": -20}}]})",
      {"pose.l_elbow.flexion", "-20"});
  expect_error(
      R"({"format": "actionfarm.actions", "version": 1, "actions": [{"name": "a", "duration_s": 1, "sync": [{"follower": "r_leg", "leader": "l_leg", "sh": 0}]}]})",
      {"sync[0].sh", "0"});
}

TEST(Database, BuildErrorsNameTheActionAndUnit) {
  Database db = builtin_database();
  ActionDesc a = *db.find_action("wave");
  a.uses.push_back({"no_such_unit", 0.0, false, 1.0});
  Result<Action> r = build_action(db, a);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("no_such_unit"), std::string::npos) << r.error().what();
  a = *db.find_action("punch");
  a.uses[2].at_s = 0.5;  // a left punch's trunk unit, moved onto the right punch
  r = build_action(db, a);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("'punch_trunk' ends"), std::string::npos) << r.error().what();
  a = *db.find_action("walk");
  a.sync.push_back({"l_knee.flexion", "r_knee.flexion", 1, 0, 1, 0});
  r = build_action(db, a);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("already driven"), std::string::npos) << r.error().what();
  a = *db.find_action("walk");
  a.sync.push_back({"l_arm", "l_leg", 1, 0, 1, 0});
  EXPECT_FALSE(build_action(db, a).ok());  // 4 DOFs vs 5
  a = *db.find_action("squat");
  a.pose[find_dof("l_knee.flexion")] = 30;  // unit starts at 0 after t=0: C0 broken
  a.uses[0].at_s = 0.2;
  a.duration_s = 3.5;
  r = build_action(db, a);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().what().find("C0"), std::string::npos) << r.error().what();
}

TEST(Database, LoadsFilesAndDirectoriesAndRejectsDuplicates) {
  std::string dir = ::testing::TempDir() + "/dbdir";
  std::filesystem::create_directories(dir);
  std::string unit = wrap_unit(
      R"("l_knee.flexion": {"segments": [{"amplitude": 10, "duration_s": 1}, {"amplitude": -10, "duration_s": 1}]})");
  ASSERT_TRUE(write_file_atomic(dir + "/a.json", unit).ok());
  Result<Database> one = load_database(dir + "/a.json");
  ASSERT_TRUE(one.ok()) << one.error().what();
  EXPECT_EQ(one->units.size(), 1u);
  ASSERT_TRUE(write_file_atomic(dir + "/b.json", unit).ok());
  Result<Database> both = load_database(dir);
  ASSERT_FALSE(both.ok());
  EXPECT_NE(both.error().what().find("b.json"), std::string::npos) << both.error().what();
  EXPECT_NE(both.error().what().find("duplicate"), std::string::npos);
  Result<Database> missing = load_database(dir + "/none.json");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.error().what().find("none.json"), std::string::npos);
}

TEST(Database, TheShippedFileIsTheBuiltinOne) {
  Result<Database> file =
      load_database(std::string(FARM_SOURCE_DIR) + "/assets/actions/vocabulary.json");
  ASSERT_TRUE(file.ok()) << file.error().what();
  EXPECT_EQ(file->action_names(), builtin_database().action_names());
  EXPECT_EQ(file->units.size(), builtin_database().units.size());
}

}  // namespace
}  // namespace farm::sim
